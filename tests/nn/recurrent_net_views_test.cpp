// RecurrentNet::from_tensors of views (what MethodWeights::load packs from a mapped file): float32
// bytes at unaligned addresses and bf16 / f16 / f64 bytes pack to exactly the weights the same
// values give from a TensorMap, and a non-finite value found by the packing pass is named.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include "nn/recurrent_net_impl.h"
#include "robustcap/base/error.h"
#include "robustcap/io/tensor_view.h"
#include "robustcap/nn/block_shape.h"
#include "robustcap/nn/recurrent_net.h"

namespace robustcap::nn {
namespace {

const BlockShape kShape{7, 24, 5, 2, {9, 12}};  // H = 24: not a multiple of the 16-float chunks

// Each tensor's values encoded as `dtype` (little-endian) in one buffer, every tensor starting
// `misalign` bytes past an 8-byte boundary; views of it.
struct EncodedTensors {
  std::vector<std::uint8_t> buffer;
  io::TensorViewMap views;
};

EncodedTensors encode(const io::TensorMap& tensors, io::ViewDType dtype, std::size_t misalign) {
  EncodedTensors e;
  std::vector<std::pair<std::string, std::size_t>> offsets;
  for (const auto& [name, t] : tensors) {
    e.buffer.resize((e.buffer.size() + 7) / 8 * 8 + misalign);
    offsets.emplace_back(name, e.buffer.size());
    for (float v : t.values) {
      std::uint8_t bytes[8];
      std::size_t n = 0;
      if (dtype == io::ViewDType::kF32) {
        std::memcpy(bytes, &v, 4);
        n = 4;
      } else if (dtype == io::ViewDType::kF64) {
        const double d = v;
        std::memcpy(bytes, &d, 8);
        n = 8;
      } else {  // bf16: the values are chosen bf16-exact
        std::uint32_t bits;
        std::memcpy(&bits, &v, 4);
        const auto half = static_cast<std::uint16_t>(bits >> 16);
        std::memcpy(bytes, &half, 2);
        n = 2;
      }
      e.buffer.insert(e.buffer.end(), bytes, bytes + n);
    }
  }
  for (const auto& [name, offset] : offsets) {
    const io::Tensor& t = tensors.at(name);
    io::TensorView v;
    v.shape = t.shape;
    v.dtype = dtype;
    v.bytes = std::span(e.buffer.data() + offset, t.values.size() * io::element_size(dtype));
    e.views.emplace(name, std::move(v));
  }
  return e;
}

void expect_same_weights(const RecurrentNet& a, const RecurrentNet& b) {
  const auto& x = a.impl();
  const auto& y = b.impl();
  auto same_matrix = [](const detail::PackedMatrix& p, const detail::PackedMatrix& q) {
    ASSERT_EQ(p.size(), q.size());
    EXPECT_EQ(0, std::memcmp(p.data(), q.data(), p.size() * sizeof(float)));
  };
  same_matrix(x.linear1.weight, y.linear1.weight);
  same_matrix(x.linear2.weight, y.linear2.weight);
  EXPECT_EQ(x.linear1.bias, y.linear1.bias);
  EXPECT_EQ(x.linear2.bias, y.linear2.bias);
  ASSERT_EQ(x.lstm.size(), y.lstm.size());
  for (std::size_t l = 0; l < x.lstm.size(); ++l) {
    same_matrix(x.lstm[l].fused, y.lstm[l].fused);
    EXPECT_EQ(x.lstm[l].bias, y.lstm[l].bias);
  }
  ASSERT_EQ(x.init_net.size(), y.init_net.size());
  for (std::size_t k = 0; k < x.init_net.size(); ++k) same_matrix(x.init_net[k].weight, y.init_net[k].weight);
  EXPECT_EQ(a.parameter_count(), b.parameter_count());
  EXPECT_EQ(a.step_bytes(), b.step_bytes());
}

TEST(RecurrentNetViews, UnalignedFloatBytesPackLikeTheValues) {
  const io::TensorMap tensors = random_block_tensors(kShape, "n", 5);
  const RecurrentNet reference = RecurrentNet::from_tensors(tensors, "n");
  for (std::size_t misalign : {0, 1, 2, 3, 5}) {
    SCOPED_TRACE(misalign);
    const EncodedTensors e = encode(tensors, io::ViewDType::kF32, misalign);
    expect_same_weights(RecurrentNet::from_tensors(e.views, "n"), reference);
  }
}

TEST(RecurrentNetViews, OtherDtypesAreConvertedOnTheWay) {
  // bf16-exact values, so bf16, f32 and f64 bytes hold the same numbers.
  io::TensorMap tensors = random_block_tensors(kShape, "n", 6);
  for (auto& [name, t] : tensors) {
    for (float& v : t.values) {
      std::uint32_t bits;
      std::memcpy(&bits, &v, 4);
      bits &= 0xffff0000u;
      std::memcpy(&v, &bits, 4);
    }
  }
  const RecurrentNet reference = RecurrentNet::from_tensors(tensors, "n");
  for (io::ViewDType dtype : {io::ViewDType::kBF16, io::ViewDType::kF64}) {
    const EncodedTensors e = encode(tensors, dtype, 3);
    expect_same_weights(RecurrentNet::from_tensors(e.views, "n"), reference);
  }
}

TEST(RecurrentNetViews, NonFiniteValueFoundWhilePackingIsNamed) {
  io::TensorMap tensors = random_block_tensors(kShape, "n", 7);
  tensors["n.rnn.weight_hh_l1"].values[30] = INFINITY;
  tensors["n.rnn.weight_hh_l1"].values[40] = NAN;
  tensors["n.linear2.bias"].values[2] = NAN;
  const EncodedTensors e = encode(tensors, io::ViewDType::kF32, 1);
  try {
    (void)RecurrentNet::from_tensors(e.views, "n");
    FAIL() << "accepted non-finite weights";
  } catch (const Error& err) {
    const std::string m = err.what();
    EXPECT_NE(m.find("n: 2 problems with the tensors"), std::string::npos) << m;
    EXPECT_NE(m.find("n.rnn.weight_hh_l1 has a non-finite value at flat index 30, expected finite weights"),
              std::string::npos)
        << m;
    EXPECT_NE(m.find("n.linear2.bias has a non-finite value at flat index 2"), std::string::npos) << m;
  }
}

TEST(RecurrentNetViews, ShortViewIsAProblemNotARead) {
  const io::TensorMap tensors = random_block_tensors(kShape, "n", 8);
  EncodedTensors e = encode(tensors, io::ViewDType::kF32, 0);
  auto& v = e.views.at("n.linear1.weight");
  v.bytes = v.bytes.first(v.bytes.size() - 4);
  try {
    (void)RecurrentNet::from_tensors(e.views, "n");
    FAIL() << "accepted a short tensor";
  } catch (const Error& err) {
    EXPECT_NE(std::string(err.what()).find("n.linear1.weight holds 167 values, expected 168 for shape [24,7]"),
              std::string::npos)
        << err.what();
  }
}

}  // namespace
}  // namespace robustcap::nn
