// The tensor convention of the nn engine.
//
// A tensor is a row-major Eigen matrix, Matrix<T>, with rows = batch entries and columns =
// features. A batch of B environments x N agents with F features is one [B*N, F] matrix whose row
// b*N + i is agent i of environment b; because the storage is row-major, the (B, N, F) array of a
// caller (an observation buffer, a replay batch) and the [B*N, F] matrix are the same bytes, so
// the two views convert without copies (AsMatrix below). In the learner the rows are time-major,
// (t, b, i) -> row (t*B + b)*N + i, so that every time step is one contiguous block of B*N rows
// (the GRU recurrence walks these blocks) and every (t, b) pair is one block of N rows (the
// attention's N x N confidence matrices).
//
// Float32 is the hot path; every op and layer is also instantiated for double, which the gradient
// checks and the PyTorch oracle tests use.
//
// Example:
//   std::vector<float> obs(B * N * F);                 // (B, N, F), row-major
//   auto x = cadp::nn::AsMatrix(obs.data(), B * N, F);  // [B*N, F] view, no copy
#ifndef CADP_CORE_NN_TENSOR_H_
#define CADP_CORE_NN_TENSOR_H_

#include <Eigen/Core>
#include <cstdint>

namespace cadp::nn {

template <typename T>
using Matrix = Eigen::Matrix<T, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using MatrixF = Matrix<float>;
using MatrixD = Matrix<double>;
using Index = Eigen::Index;

// AsMatrix: a [rows, cols] view of caller-owned row-major memory (no copy, no ownership).
template <typename T>
Eigen::Map<Matrix<T>> AsMatrix(T* data, Index rows, Index cols) {
  return Eigen::Map<Matrix<T>>(data, rows, cols);
}
template <typename T>
Eigen::Map<const Matrix<T>> AsMatrix(const T* data, Index rows, Index cols) {
  return Eigen::Map<const Matrix<T>>(data, rows, cols);
}

}  // namespace cadp::nn

#endif  // CADP_CORE_NN_TENSOR_H_
