// CGAL Advancing Front Surface Reconstruction driver for the circmesh benchmarks.
// Usage: afsr <input.xyz> <output.off>
// Input: one point per line, first three columns x y z. Output: OFF whose vertices are the
// input points in input order, faces as produced by AFSR. Prints wall seconds to stderr.
#include <CGAL/Advancing_front_surface_reconstruction.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>

#include <array>
#include <chrono>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

typedef CGAL::Exact_predicates_inexact_constructions_kernel K;
typedef K::Point_3 Point_3;
typedef std::array<std::size_t, 3> Facet;

int main(int argc, char** argv) {
  if (argc != 3) {
    std::cerr << "usage: afsr <input.xyz> <output.off>\n";
    return 2;
  }
  std::ifstream in(argv[1]);
  if (!in) {
    std::cerr << "afsr: cannot open " << argv[1] << "\n";
    return 1;
  }
  std::vector<Point_3> points;
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ls(line);
    double x, y, z;
    if (ls >> x >> y >> z) points.emplace_back(x, y, z);
  }
  auto t0 = std::chrono::steady_clock::now();
  std::vector<Facet> facets;
  CGAL::advancing_front_surface_reconstruction(points.begin(), points.end(),
                                               std::back_inserter(facets));
  auto t1 = std::chrono::steady_clock::now();
  std::ofstream out(argv[2]);
  out << "OFF\n" << points.size() << " " << facets.size() << " 0\n";
  out.precision(9);
  for (const auto& p : points) out << p.x() << " " << p.y() << " " << p.z() << "\n";
  for (const auto& f : facets) out << "3 " << f[0] << " " << f[1] << " " << f[2] << "\n";
  std::cerr << "afsr: " << points.size() << " points, " << facets.size() << " faces, "
            << std::chrono::duration<double>(t1 - t0).count() << " s\n";
  return 0;
}
