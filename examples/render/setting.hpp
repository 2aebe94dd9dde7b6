// One entry of the renderer's settings table (settings.hpp) and the builders of its kinds:
// numbers in a range, numbers or auto, choices, flags, auto flags. Each entry parses and
// checks its value (std::invalid_argument naming the key and what it accepts) and reads it back.
#pragma once

#include "integrator.hpp"
#include "renderer.hpp"
#include "scene.hpp"

#include <smc/strategy.hpp>

#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <limits>
#include <optional>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

namespace render {

// What the table sets: the renderer's options, and the strategy, whose default depends on the
// estimator.
struct render_settings {
  render_options options;  // options.strategy: the default strategy of the cached estimators
  // unset (auto): mc under bdpt (it uses no cache), else options.strategy
  std::optional<std::string> strategy;
};

// One entry of the table.
struct setting {
  enum class form {
    value,      // --name VALUE
    flag,       // --name (sets 1)
    flag_pair,  // --name (sets 1) and --no-name (sets 0)
  };
  std::string name;
  std::string values;  // what set accepts, for help and errors: "[0, 8]", "a | b"
  std::string help;
  std::string type;  // CLI11's type column: FLOAT, INT, TEXT, ...
  form kind = form::value;
  std::string help_off;  // flag_pair: help of --no-name
  // parses a value and sets the field (std::invalid_argument naming the key if refused)
  std::function<void(render_settings&, const std::string&)> set;
  // the field's value in set's syntax (the tests compare the two front ends with it)
  std::function<std::string(const render_settings&)> get;
  std::string example;  // a valid value other than the default (the tests set it)
};

namespace detail {

template <typename T>
using field_of = T& (*)(render_settings&);

// The field f of s, read only (the accessors take mutable settings).
template <typename T>
const T& read(const render_settings& s, field_of<T> f) {
  return f(const_cast<render_settings&>(s));
}

// v as text, exact (round trips) or short (%g, for ranges in help and errors)
template <typename T>
std::string format_number(T v, bool exact = true) {
  if (std::is_integral_v<T>) return std::to_string(v);
  if (std::isinf(double(v))) return v > T(0) ? "inf" : "-inf";
  char buf[40];
  const char* format = !exact ? "%g" : std::is_same_v<T, float> ? "%.9g" : "%.17g";
  std::snprintf(buf, sizeof buf, format, double(v));
  return buf;
}

[[noreturn]] inline void refuse(const std::string& key, const std::string& value,
                                const std::string& accepted) {
  throw std::invalid_argument(key + ": '" + value + "' refused (accepted: " + accepted + ")");
}

// The whole of text as a T, or nothing.
template <typename T>
std::optional<T> parse_number(const std::string& text) {
  if (text.empty() || std::isspace(static_cast<unsigned char>(text[0]))) return std::nullopt;
  char* end = nullptr;
  errno = 0;
  T v{};
  if constexpr (std::is_integral_v<T>) {
    const long long x = std::strtoll(text.c_str(), &end, 10);
    if (x < (long long)std::numeric_limits<T>::min() ||
        x > (long long)std::numeric_limits<T>::max())
      return std::nullopt;
    v = T(x);
  } else {
    v = T(std::strtod(text.c_str(), &end));
  }
  if (errno == ERANGE || end != text.c_str() + text.size()) return std::nullopt;
  return v;
}

template <typename T>
std::string range_text(T lo, T hi, bool open_low) {
  return std::string(open_low ? "(" : "[") + format_number(lo, false) + ", " +
         format_number(hi, false) + "]";
}

template <typename T>
constexpr const char* type_name() {
  return std::is_integral_v<T> ? (std::is_unsigned_v<T> ? "UINT" : "INT") : "FLOAT";
}

template <typename T>
T parse_in(const std::string& key, const std::string& v, T lo, T hi, bool open_low) {
  const std::optional<T> x = parse_number<T>(v);
  const bool low_ok = x && (open_low ? *x > lo : *x >= lo);
  if (!x || !low_ok || !(*x <= hi)) refuse(key, v, range_text(lo, hi, open_low));
  return *x;
}

// A number in [lo, hi] (open_low: (lo, hi]).
template <typename T>
setting number(const char* name, field_of<T> f, T lo, T hi, const char* help, const char* example,
               bool open_low = false) {
  setting e;
  e.name = name;
  e.values = range_text(lo, hi, open_low);
  e.help = help;
  e.type = std::string(type_name<T>()) + " in " + e.values;
  e.example = example;
  const std::string key = name;
  e.set = [=](render_settings& s, const std::string& v) {
    f(s) = parse_in(key, v, lo, hi, open_low);
  };
  e.get = [=](const render_settings& s) { return format_number(read(s, f)); };
  return e;
}

// A number in [lo, hi] (open_low: (lo, hi]) or auto (unset); legacy, the value that meant
// auto before the field was optional, is also taken for auto.
template <typename T>
setting auto_number(const char* name, field_of<std::optional<T>> f, T lo, T hi, bool open_low,
                    T legacy, const char* help, const char* example) {
  setting e;
  e.name = name;
  e.values = "auto | " + range_text(lo, hi, open_low) + " (" + format_number(legacy) + ": auto)";
  e.help = help;
  e.type = std::string(type_name<T>()) + " in " + range_text(lo, hi, open_low) + ", " +
           format_number(legacy) + " or auto";
  e.example = example;
  const std::string key = name;
  const std::string accepted = e.values;
  e.set = [=](render_settings& s, const std::string& v) {
    const std::optional<T> x = v == "auto" ? std::optional<T>(legacy) : parse_number<T>(v);
    const bool low_ok = x && (open_low ? *x > lo : *x >= lo);
    if (x && *x == legacy)
      f(s).reset();
    else if (low_ok && *x <= hi)
      f(s) = *x;
    else
      refuse(key, v, accepted);
  };
  e.get = [=](const render_settings& s) {
    const std::optional<T>& x = read(s, f);
    return x ? format_number(*x) : std::string("auto");
  };
  return e;
}

// One of the named values: each name sets its value; the get reads the value's (first) name.
template <typename T>
setting choice(const char* name, field_of<T> f, std::vector<std::pair<std::string, T>> options,
               const char* help, const char* example) {
  setting e;
  e.name = name;
  std::string list, braces;
  for (const auto& o : options) {
    list += (list.empty() ? "" : " | ") + o.first;
    braces += (braces.empty() ? "" : ",") + o.first;
  }
  e.values = list;
  e.help = help;
  e.type = "TEXT:{" + braces + "}";
  e.example = example;
  const std::string key = name, accepted = list;
  e.set = [=](render_settings& s, const std::string& v) {
    for (const auto& o : options)
      if (o.first == v) return void(f(s) = o.second);
    refuse(key, v, accepted);
  };
  e.get = [=](const render_settings& s) {
    for (const auto& o : options)
      if (o.second == read(s, f)) return o.first;
    return std::string("?");
  };
  return e;
}

// 0 | 1; on the command line the flag --name.
inline setting flag(const char* name, field_of<bool> f, const char* help) {
  setting e;
  e.name = name;
  e.values = "0 | 1";
  e.help = help;
  e.kind = setting::form::flag;
  e.example = "1";
  const std::string key = name;
  e.set = [=](render_settings& s, const std::string& v) {
    if (v != "0" && v != "1") refuse(key, v, "0 | 1");
    f(s) = v == "1";
  };
  e.get = [=](const render_settings& s) { return std::string(read(s, f) ? "1" : "0"); };
  return e;
}
// auto | 0 | 1; on the command line the flags --name and --no-name (neither: auto).
inline setting auto_flag(const char* name, field_of<std::optional<bool>> f, const char* help,
                         const char* help_off) {
  setting e;
  e.name = name;
  e.values = "auto | 0 | 1";
  e.help = help;
  e.kind = setting::form::flag_pair;
  e.help_off = help_off;
  e.example = "0";
  const std::string key = name;
  e.set = [=](render_settings& s, const std::string& v) {
    if (v == "auto")
      f(s).reset();
    else if (v == "0" || v == "1")
      f(s) = v == "1";
    else
      refuse(key, v, "auto | 0 | 1");
  };
  e.get = [=](const render_settings& s) {
    const std::optional<bool>& x = read(s, f);
    return x ? std::string(*x ? "1" : "0") : std::string("auto");
  };
  return e;
}

}  // namespace detail

}  // namespace render
