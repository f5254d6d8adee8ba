#pragma once
// Arrays rebuilt again and again (the pair list, the particles' permutation) keep their
// memory from one build to the next. A fresh block of some megabytes is mapped anew
// by the allocator and every page of it is faulted in on first touch, which on a
// virtual machine costs some microseconds a page: on the 200 000-particle bed the pair
// list's fresh arrays took 190 of the 260 ms a build took.
#include <cstddef>
#include <vector>

namespace dem {

// Makes v hold n elements (their values unspecified where v had none before), growing
// its storage with a quarter to spare: a size that wanders up and down from build to
// build then stays within it.
template <class T>
void resize_keeping(std::vector<T>& v, std::size_t n) {
  if (v.capacity() < n) {
    v.clear();
    v.reserve(n + n / 4);
  }
  v.resize(n);
}

// Makes v hold n copies of value, in storage kept as resize_keeping() keeps it.
template <class T>
void assign_keeping(std::vector<T>& v, std::size_t n, const T& value) {
  if (v.capacity() < n) {
    v.clear();
    v.reserve(n + n / 4);
  }
  v.assign(n, value);
}

}  // namespace dem
