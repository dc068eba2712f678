// The only translation unit of the mapping module that includes PCL.
#include "mapping/pcl_cloud.h"

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/search/kdtree.h>
#include <pcl/surface/gp3.h>
// The triangulation's templates are compiled here rather than taken from
// libpcl_surface: that library depends on VTK, whose loading took about a
// third of the CLI's start-up.
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <exception>
#include <fstream>
#include <limits>
#include <locale>
#include <pcl/surface/impl/gp3.hpp>
#include <pcl/surface/impl/reconstruction.hpp>
// Likewise the kd-tree's (pcl::search::KdTree over pcl::KdTreeFLANN): from
// libpcl_search they brought libpcl_octree and libpcl_kdtree along, ≈ 8 000
// symbol relocations and 15–20 ms of the module's loading.
#include <pcl/kdtree/impl/kdtree_flann.hpp>
#include <pcl/search/impl/kdtree.hpp>
#include <pcl/search/impl/organized.hpp>
#include <pcl/search/impl/search.hpp>
#include <sstream>

namespace feeler::mapping::internal {
namespace {

pcl::PointCloud<pcl::PointXYZ>::Ptr ToXyz(const std::vector<FusedPoint>& points) {
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
  cloud->reserve(points.size());
  for (const FusedPoint& p : points)
    cloud->push_back(pcl::PointXYZ(static_cast<float>(p.p_W.x()),
                                   static_cast<float>(p.p_W.y()),
                                   static_cast<float>(p.p_W.z())));
  return cloud;
}

}  // namespace

void EstimateNormals(const std::vector<Eigen::Vector3d>& prior, double radius_m,
                     double planar_extent_sigmas, std::vector<FusedPoint>* points,
                     std::vector<float>* curvature) {
  const int n = static_cast<int>(points->size());
  curvature->assign(n, std::numeric_limits<float>::quiet_NaN());
  if (n == 0) return;
  const auto cloud = ToXyz(*points);
  pcl::search::KdTree<pcl::PointXYZ> tree;
  tree.setInputCloud(cloud);
  pcl::Indices neighbours;
  std::vector<float> squared_distances;
  for (int i = 0; i < n; ++i) {
    FusedPoint& fp = (*points)[i];
    const Eigen::Vector3d& toward_water = prior[i];
    tree.radiusSearch((*cloud)[i], radius_m, neighbours, squared_distances);
    // Principal components in double, centred on the point (the float sums
    // of a single pass lose the millimetre spread at metre coordinates).
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    double sigma = 0.0;  // Mean standard deviation of the neighbours.
    for (const auto j : neighbours) {
      mean += (*points)[j].p_W - fp.p_W;
      sigma += std::sqrt(std::max(0.0, (*points)[j].cov_W.trace() / 3.0));
    }
    const double k = static_cast<double>(neighbours.size());
    Eigen::Vector3d normal = toward_water;
    if (k >= 3) {
      mean /= k;
      sigma /= k;
      Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
      for (const auto j : neighbours) {
        const Eigen::Vector3d d = (*points)[j].p_W - fp.p_W - mean;
        cov += d * d.transpose();
      }
      cov /= k;
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
      const Eigen::Vector3d lambda = eig.eigenvalues();  // Ascending.
      const double min_spread = planar_extent_sigmas * sigma;
      if (k >= 5 && lambda(1) >= min_spread * min_spread && lambda(1) > 0.0) {
        normal = eig.eigenvectors().col(0);
        (*curvature)[i] = static_cast<float>(lambda(0) / lambda.sum());
      } else if (lambda(2) > 0.0 && toward_water.squaredNorm() > 0.0) {
        const Eigen::Vector3d e = eig.eigenvectors().col(2);
        normal = toward_water - toward_water.dot(e) * e;
      }
    }
    if (normal.norm() < 1e-9) normal = toward_water;
    if (normal.norm() < 1e-9) {
      fp.normal_W.setZero();
      continue;
    }
    normal.normalize();
    if (normal.dot(toward_water) < 0.0) normal = -normal;
    fp.normal_W = normal;
  }
}

double MedianSpacing(const std::vector<FusedPoint>& points) {
  if (points.size() < 2) return 0.0;
  const auto cloud = ToXyz(points);
  pcl::search::KdTree<pcl::PointXYZ> tree;
  tree.setInputCloud(cloud);
  pcl::Indices idx;
  std::vector<float> d2;
  std::vector<double> nearest;
  nearest.reserve(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (tree.nearestKSearch((*cloud)[i], 2, idx, d2) == 2)
      nearest.push_back(std::sqrt(d2[1]));
  }
  if (nearest.empty()) return 0.0;
  std::nth_element(nearest.begin(), nearest.begin() + nearest.size() / 2, nearest.end());
  return nearest[nearest.size() / 2];
}

bool Triangulate(const std::vector<FusedPoint>& points, double max_edge_m,
                 geometry::TriangleMesh* mesh, std::string* error) {
  mesh->vertices.clear();
  mesh->triangles.clear();
  pcl::PointCloud<pcl::PointNormal>::Ptr cloud(new pcl::PointCloud<pcl::PointNormal>);
  std::vector<int> source;  // Cloud index -> points index.
  for (std::size_t i = 0; i < points.size(); ++i) {
    const FusedPoint& p = points[i];
    if (p.normal_W.squaredNorm() < 0.5) continue;  // No normal.
    pcl::PointNormal q;
    q.x = static_cast<float>(p.p_W.x());
    q.y = static_cast<float>(p.p_W.y());
    q.z = static_cast<float>(p.p_W.z());
    q.normal_x = static_cast<float>(p.normal_W.x());
    q.normal_y = static_cast<float>(p.normal_W.y());
    q.normal_z = static_cast<float>(p.normal_W.z());
    cloud->push_back(q);
    source.push_back(static_cast<int>(i));
  }
  if (cloud->size() < 3 || !(max_edge_m > 0.0)) return true;
  std::vector<pcl::Vertices> polygons;
  try {
    pcl::search::KdTree<pcl::PointNormal>::Ptr tree(
        new pcl::search::KdTree<pcl::PointNormal>);
    tree->setInputCloud(cloud);
    pcl::GreedyProjectionTriangulation<pcl::PointNormal> gp3;
    gp3.setSearchRadius(max_edge_m);
    // The local edge bound is mu × the distance to the nearest neighbour; the
    // search radius caps it globally.
    gp3.setMu(2.5);
    gp3.setMaximumNearestNeighbors(100);
    gp3.setMaximumSurfaceAngle(M_PI / 4);
    gp3.setMinimumAngle(M_PI / 18);
    gp3.setMaximumAngle(2 * M_PI / 3);
    gp3.setNormalConsistency(true);
    gp3.setInputCloud(cloud);
    gp3.setSearchMethod(tree);
    gp3.reconstruct(polygons);
  } catch (const std::exception& e) {
    *error = std::string("surface triangulation failed: ") + e.what();
    return false;
  }
  // Vertices: the points used by some triangle, in cloud order.
  std::vector<int> vertex_of(cloud->size(), -1);
  for (const pcl::Vertices& poly : polygons) {
    if (poly.vertices.size() != 3) continue;
    int v[3];
    for (int k = 0; k < 3; ++k) {
      const auto c = poly.vertices[k];
      if (vertex_of[c] < 0) {
        vertex_of[c] = static_cast<int>(mesh->vertices.size());
        mesh->vertices.push_back(points[source[c]].p_W);
      }
      v[k] = vertex_of[c];
    }
    const Eigen::Vector3d n_sum = points[source[poly.vertices[0]]].normal_W +
                                  points[source[poly.vertices[1]]].normal_W +
                                  points[source[poly.vertices[2]]].normal_W;
    const Eigen::Vector3d& a = mesh->vertices[v[0]];
    const Eigen::Vector3d face =
        (mesh->vertices[v[1]] - a).cross(mesh->vertices[v[2]] - a);
    if (face.dot(n_sum) < 0.0) std::swap(v[1], v[2]);
    mesh->triangles.emplace_back(v[0], v[1], v[2]);
  }
  return true;
}

bool WritePcd(const std::string& path, const std::vector<FusedPoint>& points,
              const std::vector<float>& curvature, std::string* error) {
  // map.pcd: per point its position, normal, curvature, the upper triangle
  // of the covariance (m²) and the number of contacts fused. The PCD v0.7
  // file PCL's PCDWriter writes for that point type (the same bytes: header,
  // then each point's fields packed in the order of FIELDS), written
  // here so that the library does not load PCL's io library and its
  // dependencies (VTK, OpenNI, libpcap, ...) at every start. An empty map is
  // written as an ASCII PCD with no points, as PCL's binary writer refuses it.
  constexpr int kFields = 14;
  const std::size_t n = points.size();
  std::ostringstream header;
  header.imbue(std::locale::classic());
  header << "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z "
            "normal_x normal_y normal_z curvature cov_xx cov_xy cov_xz cov_yy cov_yz "
            "cov_zz count\nSIZE";
  for (int k = 0; k < kFields; ++k) header << " 4";
  header << "\nTYPE";
  for (int k = 0; k < kFields; ++k) header << (k + 1 < kFields ? " F" : " I");
  header << "\nCOUNT";
  for (int k = 0; k < kFields; ++k) header << " 1";
  header << "\nWIDTH " << n << "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " << n
         << "\nDATA " << (n == 0 ? "ascii" : "binary") << "\n";
  std::string bytes = header.str();
  const std::size_t data_idx = bytes.size();
  bytes.resize(data_idx + n * kFields * 4);
  char* out = bytes.data() + data_idx;
  for (std::size_t i = 0; i < n; ++i) {
    const FusedPoint& p = points[i];
    const float f[kFields - 1] = {
        static_cast<float>(p.p_W.x()),
        static_cast<float>(p.p_W.y()),
        static_cast<float>(p.p_W.z()),
        static_cast<float>(p.normal_W.x()),
        static_cast<float>(p.normal_W.y()),
        static_cast<float>(p.normal_W.z()),
        i < curvature.size() ? curvature[i] : std::numeric_limits<float>::quiet_NaN(),
        static_cast<float>(p.cov_W(0, 0)),
        static_cast<float>(p.cov_W(0, 1)),
        static_cast<float>(p.cov_W(0, 2)),
        static_cast<float>(p.cov_W(1, 1)),
        static_cast<float>(p.cov_W(1, 2)),
        static_cast<float>(p.cov_W(2, 2))};
    const std::int32_t count = p.count;
    std::memcpy(out, f, sizeof(f));
    std::memcpy(out + sizeof(f), &count, sizeof(count));
    out += kFields * 4;
  }
  std::ofstream file(path, std::ios::binary | std::ios::trunc);
  file.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  file.close();  // A full disk shows at the flush: the state is checked after it.
  if (!file) {
    *error = path + ": cannot write the PCD file";
    return false;
  }
  return true;
}

}  // namespace feeler::mapping::internal
