#pragma once
// The map's 3-D terrain surface as an OctoMap octree whose nodes carry the class evidence.
//
// Each observed map cell becomes one occupied leaf at (cell centre, mean rover altitude over
// the cell) — the altitude comes from the rover poses fused into the map — holding the cell's
// Dirichlet evidence alpha[K] and its observation count. Inner nodes hold the sums of their
// children, so a coarse query sees the evidence of a whole region. The tree type is registered
// with OctoMap ("TerrainOcTree"), so octomap::AbstractOcTree::read() gives it back in any
// program linking regolith_mapping; stock viewers use the ColorOcTree export instead.

#include <octomap/OcTreeNode.h>
#include <octomap/OccupancyOcTreeBase.h>

#include <array>
#include <cstdint>
#include <string>

#include "absl/status/status.h"
#include "regolith/mapping/TerrainMap.h"

namespace regolith::mapping {

class TerrainOcTreeNode : public octomap::OcTreeNode {
 public:
  static constexpr int kMaxClasses = 16;

  bool operator==(const TerrainOcTreeNode& o) const;
  void copyData(const TerrainOcTreeNode& from);
  std::istream& readData(std::istream& s);
  std::ostream& writeData(std::ostream& s) const;

  int classes() const { return classes_; }
  float alpha(int k) const { return alpha_[static_cast<std::size_t>(k)]; }
  const float* alphaData() const { return alpha_.data(); }
  float observations() const { return observations_; }
  void setEvidence(const float* alpha, int classes, float observations);
  void addEvidence(const TerrainOcTreeNode& other);

 private:
  std::uint8_t classes_ = 0;
  float observations_ = 0;
  std::array<float, kMaxClasses> alpha_{};
};

class TerrainOcTree : public octomap::OccupancyOcTreeBase<TerrainOcTreeNode> {
 public:
  explicit TerrainOcTree(double resolution);
  TerrainOcTree* create() const override { return new TerrainOcTree(resolution); }
  std::string getTreeType() const override { return "TerrainOcTree"; }
  // Leaves merge only when their evidence is identical.
  bool isNodeCollapsible(const TerrainOcTreeNode* node) const override;

  // Marks the leaf at `p` occupied and sets its evidence. False outside the tree's range.
  bool setCell(const octomap::point3d& p, const float* alpha, int classes, float observations);
  // Inner nodes: occupancy as OctoMap does it, evidence as the sum of the children.
  void updateInnerNodes();

 private:
  void updateInnerRecursive(TerrainOcTreeNode* node, unsigned depth);

  // Registers the type with OctoMap before main (the pattern of octomap::ColorOcTree).
  class Registration {
   public:
    Registration();
    void ensureLinking() {}
  };
  static Registration registration_;
};

// The snapshot's observed cells over `region` as a TerrainOcTree (one leaf per cell at the
// map's resolution). InvalidArgument for more classes than a node holds.
absl::StatusOr<std::unique_ptr<TerrainOcTree>> terrainOctree(const MapSnapshot& snapshot,
                                                             const Region& region);
absl::Status writeTerrainOctree(const std::string& path, const MapSnapshot& snapshot,
                                const Region& region);

}  // namespace regolith::mapping
