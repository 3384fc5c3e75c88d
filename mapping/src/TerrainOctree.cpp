#include "regolith/mapping/TerrainOctree.h"

#include <algorithm>

#include "absl/strings/str_cat.h"

namespace regolith::mapping {

bool TerrainOcTreeNode::operator==(const TerrainOcTreeNode& o) const {
  return value == o.value && classes_ == o.classes_ && observations_ == o.observations_ &&
         alpha_ == o.alpha_;
}

void TerrainOcTreeNode::copyData(const TerrainOcTreeNode& from) {
  OcTreeNode::copyData(from);
  classes_ = from.classes_;
  observations_ = from.observations_;
  alpha_ = from.alpha_;
}

void TerrainOcTreeNode::setEvidence(const float* alpha, int classes, float observations) {
  classes_ = static_cast<std::uint8_t>(classes);
  observations_ = observations;
  alpha_.fill(0);
  std::copy(alpha, alpha + classes, alpha_.begin());
}

void TerrainOcTreeNode::addEvidence(const TerrainOcTreeNode& other) {
  classes_ = std::max(classes_, other.classes_);
  observations_ += other.observations_;
  for (int k = 0; k < kMaxClasses; ++k) alpha_[k] += other.alpha_[k];
}

// On disk per node: occupancy log-odds, class count, observations, alpha[class count].
std::ostream& TerrainOcTreeNode::writeData(std::ostream& s) const {
  s.write(reinterpret_cast<const char*>(&value), sizeof(value));
  s.write(reinterpret_cast<const char*>(&classes_), sizeof(classes_));
  s.write(reinterpret_cast<const char*>(&observations_), sizeof(observations_));
  s.write(reinterpret_cast<const char*>(alpha_.data()),
          static_cast<std::streamsize>(sizeof(float) * classes_));
  return s;
}

std::istream& TerrainOcTreeNode::readData(std::istream& s) {
  s.read(reinterpret_cast<char*>(&value), sizeof(value));
  s.read(reinterpret_cast<char*>(&classes_), sizeof(classes_));
  s.read(reinterpret_cast<char*>(&observations_), sizeof(observations_));
  if (classes_ > kMaxClasses) {  // a corrupt file: stop here rather than overrun
    classes_ = 0;
    s.setstate(std::ios::failbit);
    return s;
  }
  alpha_.fill(0);
  s.read(reinterpret_cast<char*>(alpha_.data()),
         static_cast<std::streamsize>(sizeof(float) * classes_));
  return s;
}

TerrainOcTree::Registration TerrainOcTree::registration_;

TerrainOcTree::Registration::Registration() {
  auto* tree = new TerrainOcTree(0.1);
  tree->clearKeyRays();
  octomap::AbstractOcTree::registerTreeType(tree);
}

TerrainOcTree::TerrainOcTree(double resolution)
    : octomap::OccupancyOcTreeBase<TerrainOcTreeNode>(resolution) {
  registration_.ensureLinking();
}

bool TerrainOcTree::isNodeCollapsible(const TerrainOcTreeNode* node) const {
  if (!nodeChildExists(node, 0)) return false;
  const TerrainOcTreeNode* first = getNodeChild(node, 0);
  if (nodeHasChildren(first)) return false;
  for (unsigned i = 1; i < 8; ++i) {
    if (!nodeChildExists(node, i)) return false;
    const TerrainOcTreeNode* child = getNodeChild(node, i);
    if (nodeHasChildren(child) || !(*child == *first)) return false;
  }
  return true;
}

bool TerrainOcTree::setCell(const octomap::point3d& p, const float* alpha, int classes,
                            float observations) {
  octomap::OcTreeKey key;
  if (!coordToKeyChecked(p, key)) return false;
  TerrainOcTreeNode* node = updateNode(key, true);
  node->setEvidence(alpha, classes, observations);
  return true;
}

void TerrainOcTree::updateInnerNodes() {
  if (root) updateInnerRecursive(root, 0);
}

void TerrainOcTree::updateInnerRecursive(TerrainOcTreeNode* node, unsigned depth) {
  if (!nodeHasChildren(node)) return;
  TerrainOcTreeNode sum;
  for (unsigned i = 0; i < 8; ++i) {
    if (!nodeChildExists(node, i)) continue;
    TerrainOcTreeNode* child = getNodeChild(node, i);
    if (depth + 1 < tree_depth) updateInnerRecursive(child, depth + 1);
    sum.addEvidence(*child);
  }
  node->updateOccupancyChildren();
  node->setEvidence(sum.alphaData(), sum.classes(), sum.observations());
}

absl::StatusOr<std::unique_ptr<TerrainOcTree>> terrainOctree(const MapSnapshot& snapshot,
                                                             const Region& region) {
  const int K = snapshot.classes();
  if (K > TerrainOcTreeNode::kMaxClasses) {
    return absl::InvalidArgumentError(absl::StrCat(
        "octree nodes hold at most ", TerrainOcTreeNode::kMaxClasses, " classes, the map has ", K));
  }
  auto range = cellsIn(snapshot.geometry(), region);
  if (!range.ok()) return range.status();
  auto tree = std::make_unique<TerrainOcTree>(snapshot.geometry().resolution_m);
  const Layer elevation = snapshot.layer({LayerKind::kElevation}, *range);
  std::array<float, TerrainOcTreeNode::kMaxClasses> alpha{};
  for (int r = 0; r < range->rows; ++r) {
    for (int c = 0; c < range->columns; ++c) {
      const Index i{range->row0 + r, range->column0 + c};
      const auto cell = snapshot.cells().cell(i);
      if (!(cell[CellStore::kCount] > 0)) continue;
      for (int k = 0; k < K; ++k) alpha[k] = cell[CellStore::kAlpha + k];
      const Position p = snapshot.geometry().centreOf(i);
      tree->setCell(
          octomap::point3d(static_cast<float>(p.x()), static_cast<float>(p.y()), elevation(r, c)),
          alpha.data(), K, cell[CellStore::kCount]);
    }
  }
  if (tree->size() == 0) return noObservedCells(region);
  tree->updateInnerNodes();
  return tree;
}

absl::Status writeTerrainOctree(const std::string& path, const MapSnapshot& snapshot,
                                const Region& region) {
  auto tree = terrainOctree(snapshot, region);
  if (!tree.ok()) return tree.status();
  if (!(*tree)->write(path))
    return absl::PermissionDeniedError(absl::StrCat(path, ": cannot write octree"));
  return absl::OkStatus();
}

}  // namespace regolith::mapping
