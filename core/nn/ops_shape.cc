// Shape and indexing ops: ConcatCols/Rows, SliceCols/Rows, Reshape, GatherRows/Cols and the
// masked column maximum (MaskedMaxCols, MaskedArgmaxCols).
#include <limits>
#include <vector>

#include "core/nn/ops.h"
#include "core/nn/ops_internal.h"
#include "core/util/logging.h"

namespace cadp::nn {
namespace {

using ops_internal::Mat;
using ops_internal::NodeOf;
using ops_internal::TapeOf;

// ---- Shape ----

template <typename T>
void ConcatColsBackward(Tape<T>& tape, Node<T>& n) {
  Index offset = 0;
  for (int id : n.in) {
    const Index c = tape.value(id).cols();
    if (tape.requires_grad(id)) tape.AccumulateGrad(id, n.grad.middleCols(offset, c));
    offset += c;
  }
}

template <typename T>
void SliceColsBackward(Tape<T>& tape, Node<T>& n) {
  tape.ZeroedGrad(n.in[0]).middleCols(n.i[0], n.i[1]) += n.grad;
}

template <typename T>
void ConcatRowsBackward(Tape<T>& tape, Node<T>& n) {
  Index offset = 0;
  for (int id : n.in) {
    const Index r = tape.value(id).rows();
    if (tape.requires_grad(id)) tape.AccumulateGrad(id, n.grad.middleRows(offset, r));
    offset += r;
  }
}

template <typename T>
void SliceRowsBackward(Tape<T>& tape, Node<T>& n) {
  tape.ZeroedGrad(n.in[0]).middleRows(n.i[0], n.i[1]) += n.grad;
}

template <typename T>
void ReshapeBackward(Tape<T>& tape, Node<T>& n) {
  const Mat<T>& x = tape.value(n.in[0]);
  tape.AccumulateGrad(n.in[0], AsMatrix(n.grad.data(), x.rows(), x.cols()));
}

// ---- Indexing ----

template <typename T>
void GatherRowsBackward(Tape<T>& tape, Node<T>& n) {
  Mat<T>& g = tape.ZeroedGrad(n.in[0]);
  for (size_t k = 0; k < n.idx.size(); ++k) g.row(n.idx[k]) += n.grad.row(k);
}

template <typename T>
void GatherColsBackward(Tape<T>& tape, Node<T>& n) {
  Mat<T>& g = tape.ZeroedGrad(n.in[0]);
  for (Index r = 0; r < g.rows(); ++r) g(r, n.idx[r]) += n.grad(r, 0);
}

}  // namespace

template <typename T>
Var<T> ConcatCols(const std::vector<Var<T>>& parts) {
  CADP_CHECK(!parts.empty()) << "ConcatCols of nothing";
  Tape<T>& tape = TapeOf(parts[0]);
  const Index rows = parts[0].rows();
  Index cols = 0;
  for (const Var<T>& p : parts) {
    CADP_CHECK(p.rows() == rows) << "ConcatCols: row counts differ";
    cols += p.cols();
  }
  Var<T> out = tape.NewNode(&ConcatColsBackward<T>, parts);
  Mat<T>& y = NodeOf(out).value;
  y.resize(rows, cols);
  Index offset = 0;
  for (const Var<T>& p : parts) {
    y.middleCols(offset, p.cols()) = p.value();
    offset += p.cols();
  }
  return out;
}

template <typename T>
Var<T> SliceCols(Var<T> x, Index start, Index count) {
  CADP_CHECK(start >= 0 && count >= 0 && start + count <= x.cols()) << "SliceCols out of range";
  Var<T> out = TapeOf(x).NewNode(&SliceColsBackward<T>, {x});
  Node<T>& n = NodeOf(out);
  n.i[0] = start;
  n.i[1] = count;
  n.value = x.value().middleCols(start, count);
  return out;
}

template <typename T>
Var<T> ConcatRows(const std::vector<Var<T>>& parts) {
  CADP_CHECK(!parts.empty()) << "ConcatRows of nothing";
  Tape<T>& tape = TapeOf(parts[0]);
  const Index cols = parts[0].cols();
  Index rows = 0;
  for (const Var<T>& p : parts) {
    CADP_CHECK(p.cols() == cols) << "ConcatRows: column counts differ";
    rows += p.rows();
  }
  Var<T> out = tape.NewNode(&ConcatRowsBackward<T>, parts);
  Mat<T>& y = NodeOf(out).value;
  y.resize(rows, cols);
  Index offset = 0;
  for (const Var<T>& p : parts) {
    y.middleRows(offset, p.rows()) = p.value();
    offset += p.rows();
  }
  return out;
}

template <typename T>
Var<T> SliceRows(Var<T> x, Index start, Index count) {
  CADP_CHECK(start >= 0 && count >= 0 && start + count <= x.rows()) << "SliceRows out of range";
  Var<T> out = TapeOf(x).NewNode(&SliceRowsBackward<T>, {x});
  Node<T>& n = NodeOf(out);
  n.i[0] = start;
  n.i[1] = count;
  n.value = x.value().middleRows(start, count);
  return out;
}

template <typename T>
Var<T> Reshape(Var<T> x, Index rows, Index cols) {
  CADP_CHECK(rows * cols == x.value().size())
      << "Reshape to [" << rows << "," << cols << "] of " << x.value().size() << " elements";
  Var<T> out = TapeOf(x).NewNode(&ReshapeBackward<T>, {x});
  NodeOf(out).value = AsMatrix(x.value().data(), rows, cols);
  return out;
}

template <typename T>
Var<T> GatherRows(Var<T> x, const std::vector<int>& index) {
  Var<T> out = TapeOf(x).NewNode(&GatherRowsBackward<T>, {x});
  Node<T>& n = NodeOf(out);
  const Mat<T>& xv = x.value();
  n.value.resize(static_cast<Index>(index.size()), xv.cols());
  n.idx.assign(index.begin(), index.end());
  for (size_t k = 0; k < index.size(); ++k) {
    CADP_CHECK(index[k] >= 0 && index[k] < xv.rows()) << "GatherRows: index out of range";
    n.value.row(k) = xv.row(index[k]);
  }
  return out;
}

template <typename T>
Var<T> GatherCols(Var<T> x, const std::vector<int>& index) {
  CADP_CHECK(static_cast<Index>(index.size()) == x.rows()) << "GatherCols: one index per row";
  Var<T> out = TapeOf(x).NewNode(&GatherColsBackward<T>, {x});
  Node<T>& n = NodeOf(out);
  const Mat<T>& xv = x.value();
  n.value.resize(xv.rows(), 1);
  n.idx.assign(index.begin(), index.end());
  for (Index r = 0; r < xv.rows(); ++r) {
    CADP_CHECK(index[r] >= 0 && index[r] < xv.cols()) << "GatherCols: index out of range";
    n.value(r, 0) = xv(r, index[r]);
  }
  return out;
}

template <typename T>
std::vector<int> MaskedArgmaxCols(const Matrix<T>& x, const Matrix<T>& avail) {
  CADP_CHECK(avail.rows() == x.rows() && avail.cols() == x.cols()) << "avail shape";
  std::vector<int> out(x.rows(), -1);
  for (Index r = 0; r < x.rows(); ++r) {
    T best = -std::numeric_limits<T>::infinity();
    for (Index c = 0; c < x.cols(); ++c) {
      if (avail(r, c) != T(0) && (out[r] < 0 || x(r, c) > best)) {
        best = x(r, c);
        out[r] = static_cast<int>(c);
      }
    }
    CADP_CHECK(out[r] >= 0) << "MaskedArgmaxCols: row " << r << " has no available column";
  }
  return out;
}

template <typename T>
Var<T> MaskedMaxCols(Var<T> x, const Matrix<T>& avail) {
  return GatherCols(x, MaskedArgmaxCols(x.value(), avail));
}

#define CADP_NN_INSTANTIATE_SHAPE(T)                           \
  template Var<T> ConcatCols(const std::vector<Var<T>>&);      \
  template Var<T> SliceCols(Var<T>, Index, Index);             \
  template Var<T> ConcatRows(const std::vector<Var<T>>&);      \
  template Var<T> SliceRows(Var<T>, Index, Index);             \
  template Var<T> Reshape(Var<T>, Index, Index);               \
  template Var<T> GatherCols(Var<T>, const std::vector<int>&); \
  template Var<T> GatherRows(Var<T>, const std::vector<int>&); \
  template Var<T> MaskedMaxCols(Var<T>, const Matrix<T>&);     \
  template std::vector<int> MaskedArgmaxCols(const Matrix<T>&, const Matrix<T>&);

CADP_NN_INSTANTIATE_SHAPE(float)
CADP_NN_INSTANTIATE_SHAPE(double)

}  // namespace cadp::nn
