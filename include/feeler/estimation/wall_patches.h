// Wall landmarks: planar patches made from contacts (SYSTEM.md §2 frames).
//
// A patch is the plane n·x = d (n unit, out of the wall, in W; x a point of
// the wall surface, m) over the extent it was touched: the centroid of its
// contacts and the largest in-plane distance of one of them from it. It is
// fitted to its contacts by weighted least squares on the point-to-plane
// distance (weights 1 / σ², σ² = nᵀ Σ_C n + σ_model²) with a prior on the
// normal from the contact normals (the force direction of each tap), of
// standard deviation normal_prior_std_rad: the minimum of
//   Σ w_i (nᵀ(p_i − c))² + λ (1 − (n̄ᵀ n)²),  λ = 1 / σ_n²,
// over unit n, i.e. the smallest eigenvector of C + λ (I − n̄ n̄ᵀ), C the
// weighted scatter. The prior keeps a patch touched along one line (one tap's
// sweep) from turning about that line. The covariance is over (δn₁, δn₂, δd):
// the normal's tilt about the patch's two in-plane axes t₁, t₂ (rad) and the
// offset at the centroid (m), the inverse of the fit's information
//   [ TᵀCT + λ I₂   0 ;  0   Σ w_i ].
// Contacts of one tap share their pose error, so δd is optimistic by up to
// the pose's position σ (≈ 0.2 mm with the batch smoother).
//
// Association (Add): a contact joins the patch that minimises the
// point-to-plane Mahalanobis distance e² / (σ_C² + σ_patch²(p)), among the
// patches within gate_sigma of it whose centroid is within patch_radius_m in
// the plane and whose normal is within normal_gate_rad of the contact's (when
// it has one); otherwise it starts a new patch. σ_patch²(p) = var δd +
// (p − c)ᵀ T Σ_n Tᵀ (p − c). Merge: two patches whose normals agree within
// normal_gate_rad, whose centroids each lie within merge_gate_sigma of the
// other's plane, and whose union stays within patch_radius_m become one.
//
// Curved walls are covered by many small patches: patch_radius_m bounds the
// sagitta a²/(2R) a plane leaves on a curve of radius R (see the closing
// figures for the chosen size).
//
// Not thread-safe; Add allocates when a patch is created (offline and
// per-keyframe use).
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

namespace feeler::estimation {

struct WallPatch {
  Eigen::Vector3d n_W = Eigen::Vector3d::UnitX();  ///< Unit, out of the wall.
  double d_m = 0.0;                                ///< Plane n·x = d (m).
  Eigen::Vector3d centroid_W = Eigen::Vector3d::Zero();
  /// The touched extent: the largest in-plane distance of a contact from the
  /// centroid (m).
  double radius_m = 0.0;
  int contacts = 0;
  /// Over (δn₁, δn₂, δd): tilts about t₁, t₂ (rad) and the offset at the
  /// centroid (m). t₁, t₂: TangentBasis(n_W).
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Identity();
  /// The contacts' in-plane spread: their second moment about the centroid
  /// over (t₁, t₂), weighted as in the fit (m²).
  Eigen::Matrix2d spread_m2 = Eigen::Matrix2d::Zero();
  /// The contacts' variance along n, their weights' harmonic mean N / Σ w
  /// (m², model_std_m² included).
  double contact_var_m2 = 0.0;

  /// Signed distance of x from the plane (m), positive outside the wall.
  double Distance(const Eigen::Vector3d& x) const { return n_W.dot(x) - d_m; }
  /// The variance of the plane's position at x along n (m²).
  double PlaneVarianceAt(const Eigen::Vector3d& x) const;
};

/// The tilt σ (rad) to which a patch's contacts can set its normal about
/// its best-spanned in-plane axis, with its normal prior (prior_std_rad).
/// The contacts' errors along n are shared by neighbouring contacts (a tap's
/// pose error, the rod's model error, the wall's roughness), so N contacts
/// over a spread s do not tilt-constrain the plane to σ / (s √N), the fit's
/// covariance, but to σ / s, one contact's worth at the spread:
///   1 / sqrt(λ_max(spread) / σ² + 1 / prior_std²),  σ² = contact_var_m2.
/// Above a bound the patch is point-like: the contacts do not set its normal
/// in any direction, however many there are.
double TiltFloorStd(const WallPatch& patch, double prior_std_rad);

/// The tilt covariance over (δn₁, δn₂) at that floor: one contact's worth of
/// information at the spread, with the prior,
///   ( spread_m2 / contact_var_m2 + I / prior_std² )⁻¹;
/// its smaller axis's σ is TiltFloorStd. The honest tilt covariance of a
/// patch whose contacts share their errors (a point-like one, whose normal
/// the batch smoother holds), in place of the fit's N-fold one.
Eigen::Matrix2d TiltFloorCovariance(const WallPatch& patch, double prior_std_rad);

/// A patch whose contacts do not set its normal in any direction: they add
/// less than a quarter of the prior's tilt information about their
/// best-spread axis (λ_max(spread) / σ² < 0.25 / prior_std², i.e.
/// TiltFloorStd > prior_std / √1.25). With σ = 0.7 mm and the 0.1 rad prior:
/// a spread below 3.5 mm RMS (many contacts on one spot, the ROV holding
/// station); one tap's sweep along the wall spreads 5-9 mm.
bool IsPointLike(const WallPatch& patch, double prior_std_rad);

/// Two unit vectors completing n (unit) to a right-handed orthonormal basis.
void TangentBasis(const Eigen::Vector3d& n, Eigen::Vector3d* t1, Eigen::Vector3d* t2);

class WallPatchMap {
 public:
  struct Options {
    /// Largest in-plane distance from a patch's centroid at which a contact
    /// joins it (m): the patch size.
    double patch_radius_m = 0.1;
    /// Point-to-plane gate, in standard deviations (3: 99.7 % of inliers).
    double gate_sigma = 3.0;
    /// Largest angle between a contact's normal and the patch's, and between
    /// two patches that merge (rad).
    double normal_gate_rad = 0.35;
    /// The contact normals' prior on a patch's normal (rad).
    double normal_prior_std_rad = 0.1;
    /// Centroid-to-plane gate for merging, in standard deviations.
    double merge_gate_sigma = 3.0;
    /// Unmodelled error of a contact along the normal (m), added to its
    /// variance: the wall's roughness and curvature within a patch.
    double model_std_m = 3e-4;

    /// False with `*error` naming the first field out of range.
    bool IsValid(std::string* error) const;
  };

  /// Aborts on invalid options (programmer error: check IsValid).
  explicit WallPatchMap(const Options& options);

  /// Associates a contact point p_WC (covariance cov_W, m²) with wall normal
  /// normal_W (unit, or zero when unknown) and returns its patch's index.
  int Add(const Eigen::Vector3d& p_WC, const Eigen::Matrix3d& cov_W,
          const Eigen::Vector3d& normal_W);
  /// Merges every consistent pair, repeatedly; returns the number of merges.
  /// Patch indices change: assignment() follows them.
  int MergeConsistent();
  /// Sets a patch's plane (n unit) after a joint solve; keeps its contacts.
  void SetPlane(int patch, const Eigen::Vector3d& n_W, double d_m);

  /// The point-to-plane Mahalanobis distance² of a contact to patch i.
  double Mahalanobis2(int patch, const Eigen::Vector3d& p_WC,
                      const Eigen::Matrix3d& cov_W) const;

  const std::vector<WallPatch>& patches() const { return patches_; }
  /// The patch of every contact added, in the order added.
  const std::vector<int>& assignment() const { return assignment_; }
  /// The contact normals' mean direction of patch i (unit): its prior.
  Eigen::Vector3d PriorNormal(int patch) const;
  const Options& options() const { return options_; }

 private:
  // Sufficient statistics of a patch's contacts, about `origin` (the first
  // contact) against cancellation.
  struct Stats {
    Eigen::Vector3d origin = Eigen::Vector3d::Zero();
    double w = 0.0;                                // Σ w
    Eigen::Vector3d s1 = Eigen::Vector3d::Zero();  // Σ w (p − o)
    Eigen::Matrix3d s2 = Eigen::Matrix3d::Zero();  // Σ w (p − o)(p − o)ᵀ
    Eigen::Vector3d normal_sum = Eigen::Vector3d::Zero();
    Eigen::Vector3d prior_n = Eigen::Vector3d::UnitX();
    int n = 0;
  };
  void Accumulate(Stats* s, const Eigen::Vector3d& p, double w,
                  const Eigen::Vector3d& normal) const;
  void Fit(const Stats& s, WallPatch* patch) const;
  double ContactVariance(const Eigen::Vector3d& n, const Eigen::Matrix3d& cov_W) const;

  Options options_;
  std::vector<WallPatch> patches_;
  std::vector<Stats> stats_;
  std::vector<int> assignment_;
};

}  // namespace feeler::estimation
