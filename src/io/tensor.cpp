#include "robustcap/io/tensor.h"

#include "robustcap/base/error.h"

namespace robustcap::io {

std::string Tensor::shape_text() const { return shape_string(shape); }

}  // namespace robustcap::io
