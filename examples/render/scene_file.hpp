// Scenes by name or from a JSON scene file (docs/scenes.md, "Scene files"; parsed with
// nlohmann-json, meshes read with tinyobjloader, both from Debian).
//   testbed     the paper's §5 test-bed (scene.hpp), built in code;
//   two-lights  the paper's Figure 4: the Stanford bunny on a floor in fog, lit by a large dim
//               quad and a small intense sphere, both hit implicitly (examples/scenes/);
//   cloud       the paper's Figure 5: a procedural voxel cloud lit by a sun (examples/scenes/);
//   window      the paper's Figure 6: a dusty closed room lit through a window of coloured
//               panes from an emitter outside (examples/scenes/);
//   halfspace   a semi-infinite medium of albedo 0.99 under a unit sky (scene.hpp), built in
//               code: the deep-media check against Chandrasekhar's closed form;
//   a path      any scene file ending in .json.
#pragma once

#include "scene.hpp"

#include <optional>
#include <string>
#include <vector>

namespace render {

// The built-in scene names.
std::vector<std::string> scene_names();
// A built-in scene, or the file at `name` if it ends in ".json". Throws std::runtime_error
// (with the file, and the JSON path of a bad value) on any error.
world load_scene(const std::string& name);
// Sets the scene's albedo and g where given (the half-space's box follows them:
// world::fit_halfspace).
void override_medium(world& scene, std::optional<float> albedo, std::optional<float> anisotropy);
// A scene file; relative mesh paths are resolved against the file's directory.
world load_scene_file(const std::string& path);
// The same from JSON text (`directory` resolves mesh paths, `origin` names it in errors).
world parse_scene(const std::string& json_text, const std::string& directory,
                  const std::string& origin);

}  // namespace render
