// Bindings for raycast.hpp (wrapped by bubble_explore/*.py).
#include "bindings.hpp"

namespace bubble::py {

void bind_raycast(pybind11::module_& m) { (void)m; }

}  // namespace bubble::py
