// Fuzz target: torch.save checkpoints (zip archive + pickle), the authors' weights and datasets.
// Every accepted tensor holds numel() elements of its dtype.
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <variant>

#include "io_fuzz.h"
#include "robustcap/io/torch_checkpoint.h"

namespace {

using namespace robustcap::io;

std::size_t element_bytes(TorchDType d) {
  switch (d) {
    case TorchDType::kFloat64: case TorchDType::kInt64: return 8;
    case TorchDType::kFloat32: case TorchDType::kInt32: return 4;
    case TorchDType::kFloat16: case TorchDType::kBFloat16: case TorchDType::kInt16: return 2;
    default: return 1;
  }
}

// Walks the object tree (depth-limited: the reader bounds nesting itself).
void check(const PyObject& o, int depth) {
  if (depth > 10000) return;
  if (const TorchTensor* t = o.as_tensor()) {
    if (t->numel() < 0 || t->data.size() != static_cast<std::size_t>(t->numel()) * element_bytes(t->dtype)) {
      std::fprintf(stderr, "torch_checkpoint_fuzz: a tensor with %zu bytes for %lld elements\n", t->data.size(),
                   static_cast<long long>(t->numel()));
      std::abort();
    }
  } else if (const PyList* l = o.as_list()) {
    for (const auto& x : *l) check(*x, depth + 1);
  } else if (const PyTuple* tu = o.as_tuple()) {
    for (const auto& x : tu->items) check(*x, depth + 1);
  } else if (const PyDict* d = o.as_dict()) {
    for (const auto& [k, v] : d->items) {
      check(*k, depth + 1);
      check(*v, depth + 1);
    }
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  robustcap::fuzz::expect_parse_or_error("torch_checkpoint_fuzz", [&] {
    const PyObjectPtr root = parse_torch_file({data, size}, "fuzz.pt");
    if (!root) {
      std::fprintf(stderr, "torch_checkpoint_fuzz: accepted with no object\n");
      std::abort();
    }
    check(*root, 0);
  });
  // The in-place state-dict reader (what MethodWeights::load uses): every view holds exactly its
  // shape's bytes, inside the input or in buffers of the result.
  robustcap::fuzz::expect_parse_or_error("torch_checkpoint_fuzz", [&] {
    const MappedTensors file = view_torch_state_dict({data, size}, "fuzz.pt");
    for (const auto& [name, v] : file.tensors) {
      if (v.numel() < 0 || v.bytes.size() != static_cast<std::size_t>(v.numel()) * element_size(v.dtype)) {
        std::fprintf(stderr, "torch_checkpoint_fuzz: view %s: %zu bytes for %lld elements\n", name.c_str(),
                     v.bytes.size(), static_cast<long long>(v.numel()));
        std::abort();
      }
      (void)v.to_f32();
    }
  });
  return 0;
}
