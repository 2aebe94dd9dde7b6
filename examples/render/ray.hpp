// A ray of the reference renderer.
#pragma once

#include <glm/vec3.hpp>

namespace render {

struct ray {
  glm::vec3 o;
  glm::vec3 d;  // unit
};

}  // namespace render
