#include "clients/cpp/npz.h"

#include <zip.h>

#include <cstring>
#include <memory>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"

namespace cadp {
namespace {

void Put16(std::string* out, uint32_t v) {
  out->push_back(static_cast<char>(v & 0xFF));
  out->push_back(static_cast<char>((v >> 8) & 0xFF));
}

uint64_t Get(const std::string& s, size_t at, int bytes) {
  uint64_t v = 0;
  for (int k = bytes - 1; k >= 0; --k) v = (v << 8) | static_cast<unsigned char>(s[at + k]);
  return v;
}

constexpr char kNpyMagic[] = "\x93NUMPY";

const char* Descr(NpyArray::Type t) {
  switch (t) {
    case NpyArray::Type::kFloat32:
      return "<f4";
    case NpyArray::Type::kUint8:
      return "|u1";
    case NpyArray::Type::kInt64:
      return "<i8";
  }
  return "";
}

// The value of `key` in a .npy header dict, up to the next top-level comma or the closing
// brace ("'<f4'", "False", "(3, 4)").
absl::StatusOr<std::string> HeaderValue(const std::string& header, const std::string& key) {
  const std::string quoted = absl::StrCat("'", key, "'");
  size_t at = header.find(quoted);
  if (at == std::string::npos) {
    return absl::InvalidArgumentError(absl::StrCat("npy header has no ", quoted, ": ", header));
  }
  at = header.find(':', at + quoted.size());
  if (at == std::string::npos) return absl::InvalidArgumentError("npy header: missing ':'");
  ++at;
  while (at < header.size() && header[at] == ' ') ++at;
  size_t end = at;
  if (end < header.size() && header[end] == '(') {
    end = header.find(')', end);
    if (end == std::string::npos) return absl::InvalidArgumentError("npy header: open shape");
    ++end;
  } else {
    while (end < header.size() && header[end] != ',' && header[end] != '}') ++end;
  }
  return std::string(absl::StripAsciiWhitespace(header.substr(at, end - at)));
}

// A libzip archive, discarded unless zip_close() took it.
struct ZipDiscard {
  void operator()(zip_t* zip) const { zip_discard(zip); }
};
using ZipArchive = std::unique_ptr<zip_t, ZipDiscard>;

std::string ZipErrorText(int code) {
  zip_error_t error;
  zip_error_init_with_code(&error, code);
  std::string text = zip_error_strerror(&error);
  zip_error_fini(&error);
  return text;
}

}  // namespace

NpyArray NpyArray::Float(std::string name, std::vector<int64_t> shape, std::vector<float> values) {
  NpyArray a;
  a.name = std::move(name);
  a.type = Type::kFloat32;
  a.shape = std::move(shape);
  a.floats = std::move(values);
  return a;
}

NpyArray NpyArray::Bytes(std::string name, std::vector<uint8_t> values) {
  NpyArray a;
  a.name = std::move(name);
  a.type = Type::kUint8;
  a.shape = {static_cast<int64_t>(values.size())};
  a.bytes = std::move(values);
  return a;
}

int64_t NpyArray::size() const {
  int64_t n = 1;
  for (int64_t d : shape) n *= d;
  return n;
}

std::string EncodeNpy(const NpyArray& array) {
  std::string shape;
  for (int64_t d : array.shape) absl::StrAppend(&shape, d, ", ");
  if (array.shape.size() > 1) shape.resize(shape.size() - 2);  // "(3, 4)"; 1-D keeps "(5,)"
  if (array.shape.size() == 1) shape.resize(shape.size() - 1);
  std::string header = absl::StrCat("{'descr': '", Descr(array.type),
                                    "', 'fortran_order': False, 'shape': (", shape, "), }");
  // Magic (6) + version (2) + length (2) + header, padded with spaces to a multiple of 64 and
  // ended by a newline, as numpy writes it.
  const size_t unpadded = 10 + header.size() + 1;
  header.append((64 - unpadded % 64) % 64, ' ');
  header.push_back('\n');
  std::string out(kNpyMagic, 6);
  out.push_back(1);
  out.push_back(0);
  Put16(&out, static_cast<uint32_t>(header.size()));
  out += header;
  switch (array.type) {
    case NpyArray::Type::kFloat32:
      out.append(reinterpret_cast<const char*>(array.floats.data()), array.floats.size() * 4);
      break;
    case NpyArray::Type::kUint8:
      out.append(reinterpret_cast<const char*>(array.bytes.data()), array.bytes.size());
      break;
    case NpyArray::Type::kInt64:
      out.append(reinterpret_cast<const char*>(array.ints.data()), array.ints.size() * 8);
      break;
  }
  return out;
}

absl::StatusOr<NpyArray> DecodeNpy(const std::string& bytes, const std::string& name) {
  auto bad = [&](const std::string& why) {
    return absl::InvalidArgumentError(absl::StrCat("array '", name, "': ", why));
  };
  if (bytes.size() < 10 || bytes.compare(0, 6, kNpyMagic, 6) != 0) return bad("not a .npy array");
  const int major = static_cast<unsigned char>(bytes[6]);
  const size_t len_bytes = major == 1 ? 2 : 4;
  if (major < 1 || major > 3) return bad(absl::StrCat("unsupported .npy version ", major));
  const size_t header_len = Get(bytes, 8, static_cast<int>(len_bytes));
  const size_t data_at = 8 + len_bytes + header_len;
  if (data_at > bytes.size()) return bad("truncated header");
  const std::string header = bytes.substr(8 + len_bytes, header_len);
  NpyArray a;
  a.name = name;
  auto descr = HeaderValue(header, "descr");
  auto fortran = HeaderValue(header, "fortran_order");
  auto shape = HeaderValue(header, "shape");
  if (!descr.ok()) return descr.status();
  if (!fortran.ok()) return fortran.status();
  if (!shape.ok()) return shape.status();
  if (*fortran != "False") return bad("Fortran-order arrays are not supported");
  std::string dims(absl::StripSuffix(absl::StripPrefix(*shape, "("), ")"));
  for (absl::string_view d : absl::StrSplit(dims, ',', absl::SkipWhitespace())) {
    int64_t v;
    if (!absl::SimpleAtoi(absl::StripAsciiWhitespace(d), &v) || v < 0) {
      return bad(absl::StrCat("bad shape ", *shape));
    }
    a.shape.push_back(v);
  }
  // The element count, bounded by the payload (a forged shape must not overflow).
  uint64_t count = 1;
  for (int64_t d : a.shape) {
    if (d != 0 && count > (bytes.size() + 1) / static_cast<uint64_t>(d)) {
      return bad(absl::StrCat("shape ", *shape, " exceeds the payload"));
    }
    count *= static_cast<uint64_t>(d);
  }
  const std::string type = descr->size() >= 2 ? descr->substr(1, descr->size() - 2) : "";
  size_t item = 0;
  if (type == "<f4" || type == "<f8") {
    a.type = NpyArray::Type::kFloat32;
    item = type == "<f4" ? 4 : 8;
  } else if (type == "|u1" || type == "<u1" || type == "|b1") {
    a.type = NpyArray::Type::kUint8;
    item = 1;
  } else if (type == "<i8" || type == "<i4") {
    a.type = NpyArray::Type::kInt64;
    item = type == "<i8" ? 8 : 4;
  } else {
    return bad(absl::StrCat("unsupported dtype ", *descr));
  }
  const size_t n = static_cast<size_t>(count);
  if (bytes.size() - data_at < n * item) {
    return bad(absl::StrCat("payload has ", bytes.size() - data_at, " bytes, shape [",
                            absl::StrJoin(a.shape, ","), "] needs ", n * item));
  }
  const char* p = bytes.data() + data_at;
  if (type == "<f4") {
    a.floats.resize(n);
    if (n > 0) std::memcpy(a.floats.data(), p, n * 4);
  } else if (type == "<f8") {
    a.floats.resize(n);
    for (size_t k = 0; k < n; ++k) {
      double d;
      std::memcpy(&d, p + 8 * k, 8);
      a.floats[k] = static_cast<float>(d);
    }
  } else if (item == 1) {
    a.bytes.assign(p, p + n);
  } else if (type == "<i8") {
    a.ints.resize(n);
    if (n > 0) std::memcpy(a.ints.data(), p, n * 8);
  } else {
    a.ints.resize(n);
    for (size_t k = 0; k < n; ++k) {
      int32_t v;
      std::memcpy(&v, p + 4 * k, 4);
      a.ints[k] = v;
    }
  }
  return a;
}

absl::Status WriteNpz(const std::string& path, const std::vector<NpyArray>& arrays) {
  if (arrays.empty()) return absl::InvalidArgumentError("an .npz file needs at least one array");
  // The members' bytes stay alive until zip_close() reads them (zip_source_buffer copies nothing).
  std::vector<std::string> members;
  members.reserve(arrays.size());
  for (const NpyArray& array : arrays) members.push_back(EncodeNpy(array));
  int code = 0;
  ZipArchive zip(zip_open(path.c_str(), ZIP_CREATE | ZIP_TRUNCATE, &code));
  if (!zip) {
    return absl::PermissionDeniedError(
        absl::StrCat("cannot write ", path, ": ", ZipErrorText(code)));
  }
  for (size_t i = 0; i < arrays.size(); ++i) {
    const std::string name = absl::StrCat(arrays[i].name, ".npy");
    zip_source_t* source = zip_source_buffer(zip.get(), members[i].data(), members[i].size(), 0);
    const zip_int64_t index =
        source == nullptr ? -1 : zip_file_add(zip.get(), name.c_str(), source, ZIP_FL_ENC_UTF_8);
    if (index < 0) zip_source_free(source);
    // Stored, as np.savez writes, and dated 1980-01-01 00:00 so that equal arrays give equal files.
    if (index < 0 || zip_set_file_compression(zip.get(), index, ZIP_CM_STORE, 0) != 0 ||
        zip_file_set_dostime(zip.get(), index, 0, 0x21, 0) != 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("cannot add ", name, " to ", path, ": ", zip_strerror(zip.get())));
    }
  }
  // libzip writes a temporary file beside `path` and renames it over `path`.
  if (zip_close(zip.get()) != 0) {
    const std::string why = absl::StrCat("cannot write ", path, ": ", zip_strerror(zip.get()));
    code = zip_error_code_zip(zip_get_error(zip.get()));
    return code == ZIP_ER_TMPOPEN || code == ZIP_ER_RENAME ? absl::PermissionDeniedError(why)
                                                           : absl::DataLossError(why);
  }
  zip.release();
  return absl::OkStatus();
}

namespace {

// Every member of an open archive; `origin` (a path, or "<bytes>") prefixes the errors.
absl::StatusOr<std::vector<NpyArray>> ReadMembers(zip_t* zip, const std::string& origin) {
  auto bad = [&](const std::string& why) {
    return absl::InvalidArgumentError(absl::StrCat(origin, ": not an .npz archive (", why, ")"));
  };
  std::vector<NpyArray> out;
  const zip_int64_t entries = zip_get_num_entries(zip, 0);
  for (zip_int64_t i = 0; i < entries; ++i) {
    zip_stat_t st;
    if (zip_stat_index(zip, i, 0, &st) != 0) return bad(zip_strerror(zip));
    const std::string member = st.name;
    if (st.comp_method != ZIP_CM_STORE) {
      return absl::UnimplementedError(
          absl::StrCat(origin, ": member ", member,
                       " is compressed (np.savez_compressed); write policy files with np.savez"));
    }
    // A stored member's size is its size in the file, which ZIP_CHECKCONS bounded by the file's.
    if (st.size != st.comp_size) return bad(absl::StrCat("member ", member, " has two sizes"));
    std::unique_ptr<zip_file_t, int (*)(zip_file_t*)> file(zip_fopen_index(zip, i, 0),
                                                           zip_fclose);
    if (!file) return bad(absl::StrCat("member ", member, ": ", zip_strerror(zip)));
    std::string data(st.size, '\0');
    // libzip checks the CRC when a read reaches the member's end, so one read past it.
    char past_end;
    if (zip_fread(file.get(), data.data(), data.size()) != static_cast<zip_int64_t>(data.size()) ||
        zip_fread(file.get(), &past_end, 1) != 0) {
      const zip_error_t* error = zip_file_get_error(file.get());
      if (zip_error_code_zip(error) == ZIP_ER_CRC) {
        return absl::DataLossError(
            absl::StrCat(origin, ": member ", member, " fails its CRC check"));
      }
      return bad(absl::StrCat("member ", member, ": ", zip_file_strerror(file.get())));
    }
    std::string name(absl::StripSuffix(member, ".npy"));
    auto array = DecodeNpy(data, name);
    if (!array.ok()) return array.status();
    out.push_back(*std::move(array));
  }
  return out;
}

}  // namespace

// ZIP_CHECKCONS: each local header must agree with its central directory entry, and the members
// must lie before the central directory.
absl::StatusOr<std::vector<NpyArray>> ReadNpz(const std::string& path) {
  int code = 0;
  ZipArchive zip(zip_open(path.c_str(), ZIP_RDONLY | ZIP_CHECKCONS, &code));
  if (!zip) {
    if (code == ZIP_ER_NOENT || code == ZIP_ER_OPEN) {
      return absl::NotFoundError(absl::StrCat("cannot open ", path, ": ", ZipErrorText(code)));
    }
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": not an .npz archive (", ZipErrorText(code), ")"));
  }
  return ReadMembers(zip.get(), path);
}

absl::StatusOr<std::vector<NpyArray>> ParseNpz(absl::string_view bytes,
                                               const std::string& origin) {
  zip_error_t error;
  zip_error_init(&error);
  // The source reads `bytes` in place (no copy, freep 0); it lives as long as the archive.
  zip_source_t* source = zip_source_buffer_create(bytes.data(), bytes.size(), 0, &error);
  if (source == nullptr) {
    std::string text = zip_error_strerror(&error);
    zip_error_fini(&error);
    return absl::ResourceExhaustedError(absl::StrCat(origin, ": ", text));
  }
  ZipArchive zip(zip_open_from_source(source, ZIP_RDONLY | ZIP_CHECKCONS, &error));
  if (!zip) {
    zip_source_free(source);
    std::string text = zip_error_strerror(&error);
    zip_error_fini(&error);
    return absl::InvalidArgumentError(
        absl::StrCat(origin, ": not an .npz archive (", text, ")"));
  }
  zip_error_fini(&error);
  return ReadMembers(zip.get(), origin);
}

}  // namespace cadp
