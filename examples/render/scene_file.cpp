#include "scene_file.hpp"

#include <tiny_obj_loader.h>
#include <nlohmann/json.hpp>

#include <glm/geometric.hpp>
#include <smc/direction.hpp>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <map>
#include <optional>
#include <set>
#include <sstream>
#include <stdexcept>

#ifndef SMC_SCENE_DIR
#define SMC_SCENE_DIR "examples/scenes"
#endif

namespace render {

namespace {

using json = nlohmann::json;

struct bad_scene : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Reads values with their JSON path in every error, and refuses unknown keys (typos).
class reader {
 public:
  reader(const json& j, std::string path) : j_(j), path_(std::move(path)) {
    if (!j_.is_object()) fail("must be an object");
  }
  void allow(std::initializer_list<const char*> keys) const {
    const std::set<std::string> ok(keys.begin(), keys.end());
    for (auto it = j_.begin(); it != j_.end(); ++it)
      if (!ok.count(it.key())) fail("unknown key '" + it.key() + "'");
  }
  bool has(const char* key) const { return j_.contains(key); }
  reader child(const char* key) const { return {at(key), path_ + "." + key}; }
  const json& at(const char* key) const {
    if (!j_.contains(key)) fail(std::string("missing '") + key + "'");
    return j_.at(key);
  }
  float number(const char* key) const {
    const json& v = at(key);
    if (!v.is_number()) fail(std::string(key) + " must be a number");
    return to_float(v.get<double>(), key);
  }
  float number(const char* key, float fallback) const { return has(key) ? number(key) : fallback; }
  glm::vec3 vec3(const char* key) const {
    const json& v = at(key);
    if (!v.is_array() || v.size() != 3) fail(std::string(key) + " must be an array of 3 numbers");
    glm::vec3 r;
    for (int i = 0; i < 3; ++i) {
      if (!v[std::size_t(i)].is_number()) fail(std::string(key) + " must be an array of 3 numbers");
      r[i] = to_float(v[std::size_t(i)].get<double>(), key);
    }
    return r;
  }
  glm::vec3 vec3(const char* key, glm::vec3 fallback) const {
    return has(key) ? vec3(key) : fallback;
  }
  std::string string(const char* key) const {
    const json& v = at(key);
    if (!v.is_string()) fail(std::string(key) + " must be a string");
    return v.get<std::string>();
  }
  [[noreturn]] void fail(const std::string& what) const { throw bad_scene(path_ + ": " + what); }
  // A JSON number as a float: finite and within float's range (a cast outside it is UB).
  float to_float(double d, const char* key) const {
    if (!(std::abs(d) <= double(std::numeric_limits<float>::max())))
      fail(std::string(key) + " must be finite (within float range)");
    return float(d);
  }
  const json& value() const { return j_; }
  const std::string& path() const { return path_; }

 private:
  const json& j_;
  std::string path_;
};

std::string join(const std::string& dir, const std::string& file) {
  if (file.empty() || file[0] == '/' || dir.empty()) return file;
  return dir + "/" + file;
}

// An OBJ's triangles (polygons fan-triangulated by tinyobjloader), all groups merged.
void read_obj(const std::string& path, std::vector<glm::vec3>& positions,
              std::vector<glm::uvec3>& triangles) {
  tinyobj::ObjReaderConfig config;
  config.triangulate = true;
  config.vertex_color = false;
  tinyobj::ObjReader obj;
  if (!obj.ParseFromFile(path, config))
    throw bad_scene(path + ": " + (obj.Error().empty() ? "cannot read the OBJ" : obj.Error()));
  const auto& v = obj.GetAttrib().vertices;
  for (std::size_t i = 0; i + 2 < v.size(); i += 3) positions.push_back({v[i], v[i + 1], v[i + 2]});
  for (const auto& shape : obj.GetShapes()) {
    const auto& idx = shape.mesh.indices;
    for (std::size_t i = 0; i + 2 < idx.size(); i += 3) {
      const int a = idx[i].vertex_index, b = idx[i + 1].vertex_index, c = idx[i + 2].vertex_index;
      if (a < 0 || b < 0 || c < 0) throw bad_scene(path + ": a face has no vertex index");
      triangles.push_back({unsigned(a), unsigned(b), unsigned(c)});
    }
  }
  if (triangles.empty()) throw bad_scene(path + ": no triangles");
}

// A pane's transmittance multiplies whole rays (world::intersect), right only where the medium
// lies wholly on one side of it: every corner on or beyond the same face of the box.
bool outside_interior(const smc::aabb& box, const glm::vec3& corner, const glm::vec3& e0,
                      const glm::vec3& e1) {
  const glm::vec3 p[4] = {corner, corner + e0, corner + e0 + e1, corner + e1};
  for (int a = 0; a < 3; ++a) {
    const float tol = 1e-5f * (box.upper[a] - box.lower[a]);
    bool below = true, above = true;
    for (const auto& q : p) {
      below = below && q[a] <= box.lower[a] + tol;
      above = above && q[a] >= box.upper[a] - tol;
    }
    if (below || above) return true;
  }
  return false;
}

glm::vec3 rotate_y(const glm::vec3& p, float degrees) {
  const float a = degrees * smc::pi / 180.0f, c = std::cos(a), s = std::sin(a);
  return {c * p.x + s * p.z, p.y, -s * p.x + c * p.z};
}

// A window: the parallelogram corner + a·edge0 + b·edge1 cut into panes, "panes" rows (along
// edge1, the first at corner) of transmittance colours (along edge0), each a pane quad.
void add_window(const reader& s, const smc::aabb& box, geometry& geo) {
  s.allow({"type", "corner", "edge0", "edge1", "panes"});
  const glm::vec3 c = s.vec3("corner"), e0 = s.vec3("edge0"), e1 = s.vec3("edge1");
  if (!outside_interior(box, c, e0, e1))
    s.fail("a window must lie on or beyond a face of the medium's box");
  const json& rows = s.at("panes");
  if (!rows.is_array() || rows.empty() || rows.size() > 64)
    s.fail("panes must be an array of 1 to 64 rows");
  const std::size_t cols = rows[0].is_array() ? rows[0].size() : 0;
  if (cols == 0 || cols > 64) s.fail("panes: a row must hold 1 to 64 colours");
  for (std::size_t j = 0; j < rows.size(); ++j) {
    if (!rows[j].is_array() || rows[j].size() != cols)
      s.fail("panes: every row must hold " + std::to_string(cols) + " colours");
    for (std::size_t i = 0; i < cols; ++i) {
      const json colour = {{"transmittance", rows[j][i]}};
      const reader m(colour,
                     s.path() + ".panes[" + std::to_string(j) + "][" + std::to_string(i) + "]");
      material mat;
      mat.transmittance = m.vec3("transmittance");
      if (!mat.filters()) m.fail("a pane's transmittance must not be 0 (use an opaque quad)");
      try {
        const std::uint32_t id = geo.add_material(mat);
        const glm::vec3 a = e0 / float(cols), b = e1 / float(rows.size());
        geo.add_quad(c + float(i) * a + float(j) * b, a, b, id);
      } catch (const std::invalid_argument& e) {
        m.fail(e.what());
      }
    }
  }
}

}  // namespace

std::vector<std::string> scene_names() {
  return {"testbed", "two-lights", "cloud", "window", "halfspace"};
}

world load_scene(const std::string& name) {
  if (name == "testbed") return world{};
  if (name == "halfspace") return world::halfspace(0.99f);
  if (name == "two-lights" || name == "cloud" || name == "window") {
    const char* dir = std::getenv("SMC_SCENE_DIR");
    return load_scene_file(std::string(dir && *dir ? dir : SMC_SCENE_DIR) + "/" + name + ".json");
  }
  if (name.size() > 5 && name.compare(name.size() - 5, 5, ".json") == 0)
    return load_scene_file(name);
  std::string known;
  for (const auto& n : scene_names()) known += " " + n;
  throw std::runtime_error("unknown scene '" + name + "' (built in:" + known +
                           "; or a scene file ending in .json)");
}

void override_medium(world& scene, std::optional<float> albedo, std::optional<float> anisotropy) {
  if (albedo) scene.albedo = *albedo;
  if (anisotropy) scene.anisotropy = *anisotropy;
  if (scene.name == "halfspace") scene.fit_halfspace();
}

world load_scene_file(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot read the scene file " + path);
  std::stringstream text;
  text << in.rdbuf();
  const std::size_t slash = path.find_last_of('/');
  return parse_scene(text.str(), slash == std::string::npos ? "." : path.substr(0, slash), path);
}

world parse_scene(const std::string& text, const std::string& directory,
                  const std::string& origin) {
  json root;
  try {
    root = json::parse(text, nullptr, true, /*ignore_comments=*/true);
  } catch (const json::parse_error& e) {
    throw std::runtime_error(origin + ": " + e.what());
  }
  try {
    const reader r(root, origin);
    r.allow({"name", "camera", "medium", "background", "sun", "materials", "shapes"});
    world w;
    w.name = r.has("name") ? r.string("name") : origin;
    if (r.has("camera")) {
      const reader c = r.child("camera");
      c.allow({"eye", "look_at", "up", "fov"});
      w.camera.eye = c.vec3("eye", w.camera.eye);
      w.camera.look_at = c.vec3("look_at", w.camera.look_at);
      w.camera.up = c.vec3("up", w.camera.up);
      w.camera.fov_degrees = c.number("fov", w.camera.fov_degrees);
      if (!(w.camera.fov_degrees > 0.0f && w.camera.fov_degrees < 180.0f))
        c.fail("fov must be in (0, 180)");
      const glm::vec3 f = w.camera.look_at - w.camera.eye;
      if (!(glm::length(f) > 0.0f) || !(glm::length(glm::cross(f, w.camera.up)) > 0.0f))
        c.fail("eye, look_at and up must span a view (distinct, up not along the view)");
    }
    {
      const reader m = r.child("medium");
      m.allow({"box", "sigma_t", "albedo", "anisotropy", "density"});
      const reader b = m.child("box");
      b.allow({"min", "max"});
      w.box = {b.vec3("min"), b.vec3("max")};
      if (!w.box.valid()) b.fail("min must be below max on every axis");
      w.sigma_t = m.number("sigma_t");
      w.albedo = m.number("albedo");
      w.anisotropy = m.number("anisotropy", 0.0f);
      if (!(w.sigma_t > 0.0f)) m.fail("sigma_t must be > 0");
      if (!(w.albedo >= 0.0f && w.albedo <= 1.0f)) m.fail("albedo must be in [0, 1]");
      if (!(w.anisotropy > -1.0f && w.anisotropy < 1.0f)) m.fail("anisotropy must be in (-1, 1)");
      if (m.has("density")) {
        const reader d = m.child("density");
        voxel_data data;
        if (d.has("procedural")) {
          d.allow({"procedural", "resolution", "seed"});
          if (d.string("procedural") != "cloud") d.fail("procedural must be \"cloud\"");
          const float res = d.number("resolution", 64.0f), seed = d.number("seed", 1.0f);
          if (!(res >= 1.0f && res <= 256.0f) || res != std::floor(res))
            d.fail("resolution must be an integer in [1, 256]");
          if (!(seed >= 0.0f && seed < 16777216.0f) || seed != std::floor(seed))
            d.fail("seed must be an integer in [0, 2^24)");
          data.resolution = glm::ivec3(int(res));
          data.values = procedural_cloud(int(res), std::uint32_t(seed));
        } else {
          d.allow({"nanovdb", "grid"});
          const std::string file = join(directory, d.string("nanovdb"));
          const std::string grid = d.has("grid") ? d.string("grid") : std::string();
          try {
            data = read_nanovdb(file, grid);
          } catch (const std::runtime_error& e) {
            d.fail(e.what());
          }
        }
        try {
          w.density = std::make_shared<voxel_medium>(w.box, data.resolution, std::move(data.values),
                                                     w.sigma_t);
        } catch (const std::invalid_argument& e) {
          d.fail(e.what());
        }
      }
    }
    if (r.has("sun")) {
      const reader l = r.child("sun");
      l.allow({"direction", "radiance"});
      const glm::vec3 d = l.vec3("direction");
      const float len = glm::length(d);
      if (!(len > 0.0f) || !std::isfinite(len)) l.fail("direction must be finite and not zero");
      w.sun.direction = glm::normalize(d);
      w.sun.radiance = l.vec3("radiance");
      for (int c = 0; c < 3; ++c)
        if (!(w.sun.radiance[c] >= 0.0f)) l.fail("radiance must be >= 0");
    }
    if (r.has("background")) {
      const reader b = r.child("background");
      b.allow({"top", "bottom", "constant"});
      if (b.has("constant")) {
        if (b.has("top") || b.has("bottom")) b.fail("either constant or top and bottom");
        w.top = w.bottom = b.vec3("constant");
      } else {
        w.top = b.vec3("top");
        w.bottom = b.vec3("bottom");
      }
      for (int c = 0; c < 3; ++c)
        if (!(w.top[c] >= 0.0f && w.bottom[c] >= 0.0f)) b.fail("radiance must be >= 0");
    }
    auto geo = std::make_shared<geometry>();
    std::map<std::string, std::uint32_t> materials;
    if (r.has("materials")) {
      const reader ms = r.child("materials");
      for (auto it = ms.value().begin(); it != ms.value().end(); ++it) {
        const reader m(it.value(), ms.path() + "." + it.key());
        m.allow({"reflectance", "emission", "transmittance"});
        material mat;
        mat.reflectance = m.vec3("reflectance", glm::vec3(0.0f));
        mat.emission = m.vec3("emission", glm::vec3(0.0f));
        mat.transmittance = m.vec3("transmittance", glm::vec3(0.0f));
        try {
          materials[it.key()] = geo->add_material(mat);
        } catch (const std::invalid_argument& e) {
          m.fail(e.what());
        }
      }
    }
    if (r.has("shapes")) {
      const json& shapes = r.at("shapes");
      if (!shapes.is_array()) r.fail("shapes must be an array");
      for (std::size_t i = 0; i < shapes.size(); ++i) {
        const reader s(shapes[i], origin + ".shapes[" + std::to_string(i) + "]");
        const std::string type = s.string("type");
        if (type == "window") {
          add_window(s, w.box, *geo);
          continue;
        }
        const std::string mname = s.string("material");
        const auto mat = materials.find(mname);
        if (mat == materials.end()) s.fail("unknown material '" + mname + "'");
        const bool pane = geo->material_of(mat->second).filters();
        if (pane && type != "quad") s.fail("a pane (transmittance) must be a quad or a window");
        try {
          if (type == "quad") {
            s.allow({"type", "material", "corner", "edge0", "edge1"});
            const glm::vec3 c = s.vec3("corner"), e0 = s.vec3("edge0"), e1 = s.vec3("edge1");
            if (pane && !outside_interior(w.box, c, e0, e1))
              s.fail("a pane must lie on or beyond a face of the medium's box");
            geo->add_quad(c, e0, e1, mat->second);
          } else if (type == "sphere") {
            s.allow({"type", "material", "centre", "radius"});
            geo->add_sphere(s.vec3("centre"), s.number("radius"), mat->second);
          } else if (type == "mesh") {
            s.allow({"type", "material", "file", "scale", "rotate_y", "translate"});
            std::vector<glm::vec3> p;
            std::vector<glm::uvec3> t;
            read_obj(join(directory, s.string("file")), p, t);
            const float scale = s.number("scale", 1.0f), angle = s.number("rotate_y", 0.0f);
            if (!(scale > 0.0f)) s.fail("scale must be > 0");
            const glm::vec3 offset = s.vec3("translate", glm::vec3(0.0f));
            for (auto& v : p) v = rotate_y(v * scale, angle) + offset;
            geo->add_mesh(p, t, mat->second);
          } else {
            s.fail("unknown shape type '" + type + "' (quad, sphere, mesh, window)");
          }
        } catch (const std::invalid_argument& e) {
          s.fail(e.what());
        }
      }
    }
    geo->commit();
    if (!geo->empty()) w.surfaces = std::move(geo);
    return w;
  } catch (const json::exception& e) {
    throw std::runtime_error(origin + ": " + e.what());
  }
}

}  // namespace render
