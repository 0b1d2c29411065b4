"""Algorithm 1: Euclidean clustering on a KD-tree and the oriented boxes of eq. 1.

Algorithm 1 grows a cluster by repeated radius searches (r_search) from each
point. The same partition is the set of connected components of the graph
"two points closer than r_search", computed without a Python loop per
point: ``cKDTree.query_pairs`` gives the edges and a whole-array
hook-and-jump pass (``_components``) the clusters. It runs on voxel
centroids (0.3 m): facts.md measured 0.8-2.9 s on the 48k raw points and
10-66 ms after the voxel grid, with the same large clusters.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

BOX_FIELDS = ("x_c", "y_c", "z_c", "roll", "pitch", "yaw", "d_len", "d_wid", "d_hei")


@dataclass
class Clusters:
    """Segmented objects of one scan (sensor frame).

    points_m : (m,3) voxel centroids that were clustered
    weight : (m,) raw points behind each centroid
    labels : (m,) cluster index, -1 for voxels in clusters outside the size limits
    n_points : (k,) raw points per cluster (the Num(O_i) of Algorithm 2)
    boxes : (k,9) eq. 1 per cluster: centre x,y,z [m], roll, pitch, yaw [rad], length, width, height [m];
        computed on first use (``box(i)`` computes one), since Algorithm 2 needs
        the boxes of the few clusters that pass its point count only.
    """

    points_m: np.ndarray
    weight: np.ndarray
    labels: np.ndarray
    n_points: np.ndarray
    _order: np.ndarray = field(default=None, repr=False)
    _bounds: np.ndarray = field(default=None, repr=False)
    _boxes: dict = field(default_factory=dict, repr=False)

    def __post_init__(self):
        if self._order is None:
            self._order = np.argsort(self.labels, kind="stable")
            self._bounds = np.searchsorted(self.labels[self._order], np.arange(self.k + 1))

    @property
    def k(self) -> int:
        return len(self.n_points)

    def members(self, i: int) -> np.ndarray:
        """Voxel indices of cluster i, ascending."""
        return self._order[self._bounds[i]:self._bounds[i + 1]]

    def box(self, i: int) -> np.ndarray:
        """Eq. 1 box (9,) of cluster i."""
        i = int(i)
        if i not in self._boxes:
            self._boxes[i] = oriented_box(self.points_m[self.members(i)])
        return self._boxes[i]

    @property
    def boxes(self) -> np.ndarray:
        return np.array([self.box(i) for i in range(self.k)]).reshape(self.k, 9)

    def footprint_diagonal_bound_m(self) -> np.ndarray:
        """(k,) upper bound of each cluster's eq. 1 footprint diagonal, without its hull.

        Both sides of the minimum-area rectangle are widths of the footprint,
        so neither exceeds its diameter D, and D is at most the diagonal of
        the axis-aligned box: diag(box) <= sqrt(2) D <= sqrt(2) diag(aabb).
        """
        if self.k == 0:
            return np.zeros(0)
        xy = self.points_m[self._order[self._bounds[0]:self._bounds[-1]], :2]
        starts = self._bounds[:-1] - self._bounds[0]
        ext = np.maximum.reduceat(xy, starts, axis=0) - np.minimum.reduceat(xy, starts, axis=0)
        return np.sqrt(2.0) * np.hypot(ext[:, 0], ext[:, 1])


def oriented_box(points_m: np.ndarray) -> np.ndarray:
    """Eq. 1 box of a cluster: gravity-aligned (roll = pitch = 0), yaw from the
    minimum-area rectangle of the footprint, so a facade's box is aligned with
    the facade rather than with the sensor axes.

    yaw [rad] is the direction of the long side, counter-clockwise from the
    sensor x axis, in (-pi/2, pi/2]. Rotating calipers over the convex-hull
    edges, vectorised (shapely's minimum_rotated_rectangle returns a polygon,
    from which yaw and sides would be re-derived anyway).
    """
    p = np.asarray(points_m, dtype=float)
    z0, z1 = p[:, 2].min(), p[:, 2].max()
    xy = p[:, :2]
    hull = _hull(xy)
    if len(hull) >= 3:
        edges = np.diff(np.vstack([hull, hull[:1]]), axis=0)
        ang = np.unique(np.mod(np.arctan2(edges[:, 1], edges[:, 0]), np.pi / 2))
        c, s = np.cos(ang), np.sin(ang)
        u = hull[:, 0, None] * c + hull[:, 1, None] * s  # (h, a) along each candidate axis
        v = -hull[:, 0, None] * s + hull[:, 1, None] * c
        area = np.ptp(u, axis=0) * np.ptp(v, axis=0)
        j = int(np.argmin(area))
        theta = ang[j]
        du, dv = np.ptp(u[:, j]), np.ptp(v[:, j])
        cu = 0.5 * (u[:, j].max() + u[:, j].min())
        cv = 0.5 * (v[:, j].max() + v[:, j].min())
        cx, cy = cu * np.cos(theta) - cv * np.sin(theta), cu * np.sin(theta) + cv * np.cos(theta)
        if dv > du:  # make yaw the direction of the long side
            theta, du, dv = theta + np.pi / 2, dv, du
    else:  # degenerate footprint (collinear or a single point)
        d = xy - xy.mean(axis=0)
        w, vec = np.linalg.eigh(d.T @ d + 1e-12 * np.eye(2))
        axis = vec[:, 1]
        theta = np.arctan2(axis[1], axis[0])
        proj = d @ axis
        du, dv = float(np.ptp(proj)) if len(p) else 0.0, 0.0
        cx, cy = xy.mean(axis=0) + axis * 0.5 * (proj.max() + proj.min())
    theta = np.mod(theta + np.pi / 2, np.pi) - np.pi / 2
    return np.array([cx, cy, 0.5 * (z0 + z1), 0.0, 0.0, theta, du, dv, z1 - z0])


def _hull(xy: np.ndarray) -> np.ndarray:
    from scipy.spatial import ConvexHull, QhullError

    if len(xy) < 3:
        return xy
    try:
        return xy[ConvexHull(xy).vertices]
    except (QhullError, ValueError):
        return np.zeros((0, 2))


def euclidean_clusters(points_m: np.ndarray, weight: np.ndarray, r_search_m: float,
                       min_points: int, max_points: int) -> Clusters:
    """Algorithm 1 on voxel centroids (see module docstring).

    Cluster sizes are counted in raw points (``weight``) so that the limits
    do not depend on the voxel size.
    """
    from scipy.spatial import cKDTree

    m = len(points_m)
    if m == 0:
        return Clusters(np.zeros((0, 3)), np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64))
    # An unbalanced tree builds in half the time and answers the same query.
    tree = cKDTree(points_m, balanced_tree=False, compact_nodes=False)
    pairs = tree.query_pairs(r_search_m, output_type="ndarray")
    comp = _components(m, pairs)
    _, comp = np.unique(comp, return_inverse=True)
    size = np.bincount(comp, weights=weight)
    keep = (size >= min_points) & (size <= max_points)
    # Renumber kept clusters by size, largest first.
    order = np.argsort(-size[keep], kind="stable")
    new_id = np.full(len(size), -1)
    new_id[np.nonzero(keep)[0][order]] = np.arange(keep.sum())
    labels = new_id[comp]
    k = int(keep.sum())
    n_points = np.bincount(labels[labels >= 0], weights=weight[labels >= 0], minlength=k).astype(np.int64)
    return Clusters(points_m, weight, labels, n_points)


def _components(m: int, pairs: np.ndarray) -> np.ndarray:
    """Connected components of the graph on m nodes with edges ``pairs`` (p,2):
    each node's label is the smallest node index of its component.

    Hook-and-jump (Shiloach-Vishkin style) in whole-array steps: every edge
    whose ends carry different root labels hooks the larger root under the
    smaller, then pointer jumping flattens the trees to their roots. Labels
    only decrease and always point to a smaller or equal index, so no cycle
    can form; the loop ends when no edge joins two roots, i.e. each label is
    constant on a component. Same partition as scipy's connected_components,
    without building a sparse matrix.
    """
    lab = np.arange(m)
    i, j = pairs[:, 0], pairs[:, 1]
    while True:
        li, lj = lab[i], lab[j]
        d = li != lj
        if not d.any():
            return lab
        li, lj = li[d], lj[d]
        i, j = i[d], j[d]  # edges already inside one tree stay there
        np.minimum.at(lab, np.maximum(li, lj), np.minimum(li, lj))
        while True:
            nxt = lab[lab]
            if np.array_equal(nxt, lab):
                break
            lab = nxt
