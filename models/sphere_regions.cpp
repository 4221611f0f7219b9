#include "magbench/models/sphere_regions.hpp"

#include <algorithm>
#include <cmath>

namespace magbench {
namespace {

// Region boundaries in z = sin(latitude): each region covers 4 pi / 100 of the sphere (area 2 pi dz per zone).
constexpr double kCapZ = 0.98;        // 1 region:   dz = 0.02
constexpr double kTemperateZ = 0.68;  // 15 regions: dz = 0.30
constexpr int kTemperate = 15;
constexpr int kTropic = 34;  // 34 regions: dz = 0.68

double longitude_of(const Vector3& d) { return std::atan2(d.y(), d.x()) + kPi; }  // 0 .. 2 pi

int cell(double longitude, int cells) {
  const int c = static_cast<int>(std::floor(longitude * cells / (2.0 * kPi)));
  return std::clamp(c, 0, cells - 1);
}

}  // namespace

int sphere_region(const Vector3& d) {
  const double z = d.z() / d.norm();
  const double lon = longitude_of(d);
  if (z > kCapZ) return 0;
  if (z < -kCapZ) return 99;
  if (z > kTemperateZ) return 1 + cell(lon, kTemperate);
  if (z < -kTemperateZ) return 84 + cell(lon, kTemperate);
  return z >= 0.0 ? 16 + cell(lon, kTropic) : 50 + cell(lon, kTropic);
}

Vector3 sphere_region_centre(int region) {
  if (region == 0) return Vector3::UnitZ();
  if (region == 99) return -Vector3::UnitZ();
  double z = 0.0, lon = 0.0;
  if (region <= 15 || region >= 84) {
    z = (region <= 15 ? 1.0 : -1.0) * 0.5 * (kCapZ + kTemperateZ);
    lon = (region - (region <= 15 ? 1 : 84) + 0.5) * 2.0 * kPi / kTemperate;
  } else {
    z = (region <= 49 ? 1.0 : -1.0) * 0.5 * kTemperateZ;
    lon = (region - (region <= 49 ? 16 : 50) + 0.5) * 2.0 * kPi / kTropic;
  }
  const double r = std::sqrt(1.0 - z * z);
  return Vector3(-r * std::cos(lon), -r * std::sin(lon), z);  // longitude_of() adds pi
}

}  // namespace magbench
