#include "core/nn/serialize.h"

#include <cstring>
#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "core/util/file_io.h"
#include "core/util/logging.h"
#include "core/util/status_macros.h"

namespace cadp::nn {
namespace {

constexpr char kMagic[8] = {'C', 'A', 'D', 'P', 'T', 'N', 'S', 'R'};

uint64_t Fnv1a64(absl::string_view bytes) {
  uint64_t h = 0xcbf29ce484222325ULL;
  for (unsigned char c : bytes) {
    h ^= c;
    h *= 0x100000001b3ULL;
  }
  return h;
}

template <typename U>
void AppendLe(std::string* out, U value) {
  static_assert(std::is_integral_v<U>);
  using Unsigned = std::make_unsigned_t<U>;
  Unsigned v = static_cast<Unsigned>(value);
  for (size_t k = 0; k < sizeof(U); ++k) {
    out->push_back(static_cast<char>(v & 0xff));
    v = static_cast<Unsigned>(v >> 8);
  }
}

// Reads little-endian values from a bounded buffer; every read is checked.
class Reader {
 public:
  explicit Reader(absl::string_view bytes) : bytes_(bytes) {}
  template <typename U>
  bool Read(U* value) {
    using Unsigned = std::make_unsigned_t<U>;
    if (bytes_.size() - pos_ < sizeof(U)) return false;
    Unsigned v = 0;
    for (size_t k = 0; k < sizeof(U); ++k) {
      v |= static_cast<Unsigned>(static_cast<unsigned char>(bytes_[pos_ + k])) << (8 * k);
    }
    pos_ += sizeof(U);
    *value = static_cast<U>(v);
    return true;
  }
  bool ReadBytes(uint64_t n, std::string* out) {
    if (bytes_.size() - pos_ < n) return false;
    out->assign(bytes_.data() + pos_, n);
    pos_ += n;
    return true;
  }
  size_t pos() const { return pos_; }

 private:
  absl::string_view bytes_;
  size_t pos_ = 0;
};

size_t ElementSize(DType dtype) { return dtype == DType::kFloat32 ? 4 : 8; }

std::string ShapeString(const std::vector<int64_t>& shape) {
  return absl::StrCat("[", absl::StrJoin(shape, ","), "]");
}

template <typename T>
constexpr DType DTypeOf() {
  return sizeof(T) == 4 ? DType::kFloat32 : DType::kFloat64;
}

// Element access as little-endian: this engine targets little-endian x86-64 (checked at compile
// time), so the bytes are the in-memory representation.
static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "serialization assumes little-endian");

}  // namespace

template <typename T>
void TensorArchive::PutMatrix(absl::string_view name, const std::vector<int64_t>& shape,
                              const Matrix<T>& m) {
  int64_t count = 1;
  for (int64_t d : shape) count *= d;
  CADP_CHECK(count == m.size()) << "PutMatrix " << name << ": shape " << ShapeString(shape)
                                << " for " << m.size() << " elements";
  Entry e;
  e.dtype = DTypeOf<T>();
  e.shape = shape;
  e.data.assign(reinterpret_cast<const char*>(m.data()), m.size() * sizeof(T));
  entries_[std::string(name)] = std::move(e);
}

void TensorArchive::PutInt(absl::string_view name, int64_t value) {
  Entry e;
  e.dtype = DType::kInt64;
  e.data.assign(reinterpret_cast<const char*>(&value), sizeof(value));
  entries_[std::string(name)] = std::move(e);
}

void TensorArchive::PutDouble(absl::string_view name, double value) {
  Entry e;
  e.dtype = DType::kFloat64;
  e.data.assign(reinterpret_cast<const char*>(&value), sizeof(value));
  entries_[std::string(name)] = std::move(e);
}

template <typename T>
absl::Status TensorArchive::GetMatrix(absl::string_view name, const std::vector<int64_t>& shape,
                                      Index rows, Index cols, Matrix<T>* out) const {
  auto it = entries_.find(name);
  if (it == entries_.end()) return absl::NotFoundError(absl::StrCat("no tensor named ", name));
  const Entry& e = it->second;
  if (e.shape != shape) {
    return absl::InvalidArgumentError(absl::StrCat(
        "tensor ", name, " has shape ", ShapeString(e.shape), ", expected ", ShapeString(shape)));
  }
  if (e.dtype == DType::kInt64) {
    return absl::InvalidArgumentError(absl::StrCat("tensor ", name, " holds integers"));
  }
  const size_t count = e.data.size() / ElementSize(e.dtype);
  // Divides rather than multiplies: rows * cols of a caller's dimensions may overflow.
  if (rows < 0 || cols < 0 ||
      (cols == 0 ? count != 0 : (static_cast<Index>(count) % cols != 0 ||
                                 static_cast<Index>(count) / cols != rows))) {
    return absl::InvalidArgumentError(absl::StrCat("tensor ", name, " has ", count,
                                                   " elements, expected ", rows, " x ", cols));
  }
  out->resize(rows, cols);
  if (e.dtype == DType::kFloat32) {
    Eigen::Map<const Eigen::VectorXf> v(reinterpret_cast<const float*>(e.data.data()), count);
    Eigen::Map<Eigen::Matrix<T, Eigen::Dynamic, 1>>(out->data(), count) = v.cast<T>();
  } else {
    Eigen::Map<const Eigen::VectorXd> v(reinterpret_cast<const double*>(e.data.data()), count);
    Eigen::Map<Eigen::Matrix<T, Eigen::Dynamic, 1>>(out->data(), count) = v.cast<T>();
  }
  return absl::OkStatus();
}

absl::StatusOr<int64_t> TensorArchive::GetInt(absl::string_view name) const {
  auto it = entries_.find(name);
  if (it == entries_.end()) return absl::NotFoundError(absl::StrCat("no entry named ", name));
  if (it->second.dtype != DType::kInt64 || !it->second.shape.empty()) {
    return absl::InvalidArgumentError(absl::StrCat("entry ", name, " is not an integer"));
  }
  int64_t v;
  std::memcpy(&v, it->second.data.data(), sizeof(v));
  return v;
}

void TensorArchive::PutRngState(absl::string_view name, const Rng::State& state) {
  for (int i = 0; i < 4; ++i) PutInt(absl::StrCat(name, ".", i), static_cast<int64_t>(state[i]));
}

absl::StatusOr<Rng::State> TensorArchive::GetRngState(absl::string_view name) const {
  Rng::State state;
  for (int i = 0; i < 4; ++i) {
    ASSIGN_OR_RETURN(int64_t v, GetInt(absl::StrCat(name, ".", i)));
    state[i] = static_cast<uint64_t>(v);
  }
  return state;
}

absl::StatusOr<double> TensorArchive::GetDouble(absl::string_view name) const {
  auto it = entries_.find(name);
  if (it == entries_.end()) return absl::NotFoundError(absl::StrCat("no entry named ", name));
  if (it->second.dtype != DType::kFloat64 || !it->second.shape.empty()) {
    return absl::InvalidArgumentError(absl::StrCat("entry ", name, " is not a scalar double"));
  }
  double v;
  std::memcpy(&v, it->second.data.data(), sizeof(v));
  return v;
}

bool TensorArchive::Contains(absl::string_view name) const {
  return entries_.find(name) != entries_.end();
}

std::string TensorArchive::Serialize() const {
  std::string out(kMagic, sizeof(kMagic));
  AppendLe<uint32_t>(&out, kVersion);
  AppendLe<uint64_t>(&out, entries_.size());
  for (const auto& [name, e] : entries_) {
    AppendLe<uint32_t>(&out, static_cast<uint32_t>(name.size()));
    out += name;
    AppendLe<uint8_t>(&out, static_cast<uint8_t>(e.dtype));
    AppendLe<uint32_t>(&out, static_cast<uint32_t>(e.shape.size()));
    for (int64_t d : e.shape) AppendLe<int64_t>(&out, d);
    AppendLe<uint64_t>(&out, e.data.size());
    out += e.data;
  }
  AppendLe<uint64_t>(&out, Fnv1a64(out));
  return out;
}

uint64_t TensorArchive::Checksum(absl::string_view bytes) { return Fnv1a64(bytes); }

absl::StatusOr<TensorArchive> TensorArchive::Parse(absl::string_view bytes) {
  if (bytes.size() < sizeof(kMagic) + 4 + 8 + 8 ||
      std::memcmp(bytes.data(), kMagic, sizeof(kMagic)) != 0) {
    return absl::InvalidArgumentError("not a tensor archive (bad magic)");
  }
  const absl::string_view body = bytes.substr(0, bytes.size() - 8);
  Reader tail(bytes.substr(bytes.size() - 8));
  uint64_t checksum = 0;
  tail.Read(&checksum);
  Reader r(body);
  std::string magic;
  r.ReadBytes(sizeof(kMagic), &magic);
  uint32_t version = 0;
  r.Read(&version);
  if (version != kVersion) {
    return absl::InvalidArgumentError(
        absl::StrCat("tensor archive version ", version, ", this build reads ", kVersion));
  }
  if (Fnv1a64(body) != checksum) return absl::DataLossError("tensor archive checksum mismatch");
  uint64_t count = 0;
  if (!r.Read(&count)) return absl::DataLossError("truncated tensor archive");
  TensorArchive archive;
  for (uint64_t k = 0; k < count; ++k) {
    uint32_t name_len = 0, rank = 0;
    uint8_t dtype = 0;
    uint64_t nbytes = 0;
    std::string name;
    Entry e;
    if (!r.Read(&name_len) || !r.ReadBytes(name_len, &name) || !r.Read(&dtype) || !r.Read(&rank) ||
        rank > 8) {
      return absl::DataLossError(absl::StrCat("corrupt tensor archive at entry ", k));
    }
    if (dtype < 1 || dtype > 3) {
      return absl::DataLossError(absl::StrCat("entry ", name, ": unknown dtype ", dtype));
    }
    e.dtype = static_cast<DType>(dtype);
    uint64_t elements = 1;
    for (uint32_t d = 0; d < rank; ++d) {
      int64_t dim = 0;
      if (!r.Read(&dim) || dim < 0 || dim > (int64_t{1} << 40)) {
        return absl::DataLossError(absl::StrCat("entry ", name, ": corrupt shape"));
      }
      e.shape.push_back(dim);
      elements *= static_cast<uint64_t>(dim);
      if (elements > (uint64_t{1} << 40)) {
        return absl::DataLossError(absl::StrCat("entry ", name, ": corrupt shape"));
      }
    }
    if (!r.Read(&nbytes) || nbytes != elements * ElementSize(e.dtype) ||
        !r.ReadBytes(nbytes, &e.data)) {
      return absl::DataLossError(absl::StrCat("entry ", name, ": corrupt data"));
    }
    if (!archive.entries_.emplace(name, std::move(e)).second) {
      return absl::DataLossError(absl::StrCat("duplicate entry ", name));
    }
  }
  if (r.pos() != body.size()) return absl::DataLossError("trailing bytes in tensor archive");
  return archive;
}

absl::Status TensorArchive::WriteFile(const std::string& path) const {
  return WriteFileAtomically(path, Serialize(), /*sync=*/true);
}

absl::StatusOr<TensorArchive> TensorArchive::ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat("cannot open ", path));
  std::ostringstream ss;
  ss << in.rdbuf();
  return Parse(ss.str());
}

template <typename T>
void SaveParameters(const ParameterList<T>& params, absl::string_view prefix,
                    TensorArchive* archive) {
  for (const NamedParameter<T>& p : params) {
    archive->PutMatrix(JoinName(prefix, p.name), p.param->shape, p.param->value);
  }
}

template <typename T>
absl::Status LoadParameters(const TensorArchive& archive, absl::string_view prefix,
                            const ParameterList<T>& params) {
  std::vector<Matrix<T>> loaded(params.size());
  for (size_t k = 0; k < params.size(); ++k) {
    const Parameter<T>& p = *params[k].param;
    RETURN_IF_ERROR(archive.GetMatrix(JoinName(prefix, params[k].name), p.shape, p.value.rows(),
                                      p.value.cols(), &loaded[k]));
  }
  for (size_t k = 0; k < params.size(); ++k) params[k].param->value = std::move(loaded[k]);
  return absl::OkStatus();
}

template void TensorArchive::PutMatrix(absl::string_view, const std::vector<int64_t>&,
                                       const Matrix<float>&);
template void TensorArchive::PutMatrix(absl::string_view, const std::vector<int64_t>&,
                                       const Matrix<double>&);
template absl::Status TensorArchive::GetMatrix(absl::string_view, const std::vector<int64_t>&,
                                               Index, Index, Matrix<float>*) const;
template absl::Status TensorArchive::GetMatrix(absl::string_view, const std::vector<int64_t>&,
                                               Index, Index, Matrix<double>*) const;
template void SaveParameters(const ParameterList<float>&, absl::string_view, TensorArchive*);
template void SaveParameters(const ParameterList<double>&, absl::string_view, TensorArchive*);
template absl::Status LoadParameters(const TensorArchive&, absl::string_view,
                                     const ParameterList<float>&);
template absl::Status LoadParameters(const TensorArchive&, absl::string_view,
                                     const ParameterList<double>&);

}  // namespace cadp::nn
