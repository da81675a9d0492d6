#pragma once
// Fixed-size arrays of Eigen values that start from a defined value.
//
// `std::array<Vec3f, N> a{};` does not zero: value-initialising an element calls Eigen's default
// constructor, which leaves the coefficients unset. Arrays of vectors and matrices that are members
// or outputs therefore start from filled(...), zero_vectors() or identity_matrices().
#include <array>
#include <cstddef>

#include "robustcap/math/rotation.h"

namespace robustcap::math {

// Every element equal to `value`.
template <std::size_t N, typename T>
std::array<T, N> filled(const T& value) {
  std::array<T, N> a;
  a.fill(value);
  return a;
}

template <std::size_t N>
std::array<Vec3f, N> zero_vectors() {
  return filled<N>(Vec3f(Vec3f::Zero()));
}

template <std::size_t N>
std::array<Mat3f, N> identity_matrices() {
  return filled<N>(Mat3f(Mat3f::Identity()));
}

}  // namespace robustcap::math
