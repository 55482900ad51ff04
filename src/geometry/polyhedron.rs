//! Convex polyhedra: the bodies of angular grains, their mass properties, and their placement in the world.
//!
//! A [`Polyhedron`] is convex, with vertices in µm or in body units, and faces as convex polygons whose
//! vertex indices run counter-clockwise seen from outside (the outward normal by the right-hand rule). It is
//! made from a point cloud as its convex hull ([`Polyhedron::hull`], parry's quickhull, whose coplanar
//! triangles are merged back into polygons), or from vertices and faces read from a file
//! ([`Polyhedron::from_faces`], which checks that they close a convex solid).
//!
//! **Mass properties** (uniform density 1) come from the fan of tetrahedra (c, p₀, pᵢ, pᵢ₊₁) over each face,
//! with c any interior point. For a tetrahedron with one vertex at the origin and edges a, b, c (columns
//! of a matrix with determinant D), the volume is D/6, the first moment D/24·(a+b+c), and the second-moment
//! tensor C = ∫ x xᵀ dV = D/120·(a aᵀ + b bᵀ + c cᵀ + (a+b+c)(a+b+c)ᵀ) (Tonon 2004, J. Math. Stat. 1,
//! 8–11; Eberly, "Polyhedral mass properties", 2002). The inertia tensor about the centroid is
//! I = tr(C̄)·1 − C̄, C̄ the second moment about the centroid. The principal axes are the eigenvectors of C̄.
//!
//! **The body frame** ([`Polyhedron::normalised`]): centroid at the origin, volume π/6 (the particle of
//! unit equivalent-volume diameter), and the principal axes of C̄ along x, y, z in order of decreasing
//! second moment, so that the longest extent lies along x and the shortest along z (for an ellipsoid the
//! body axes are its semi-axes, a ≥ b ≥ c along x, y, z).
//!
//! **In the world** a particle of equivalent-volume radius r (µm), centre p (µm, its centroid) and
//! orientation q (the unit quaternion that rotates the body frame into the world) has the vertices
//! p + 2r·R(q)·v ([`Polyhedron::world_vertices`]).

use std::f64::consts::PI;

use glamx::{DMat3, DQuat, DSymmetricEigen3, DVec3};
use serde::{Deserialize, Serialize};

/// Why a set of points or faces is not a usable convex polyhedron.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PolyhedronError {
    #[error("a convex polyhedron needs at least 4 vertices, got {0}")]
    TooFewVertices(usize),
    #[error("a vertex coordinate is not finite: {0:?}")]
    NotFinite([f64; 3]),
    #[error(
        "the points are degenerate (coplanar, collinear or coincident): they enclose no volume"
    )]
    Degenerate,
    #[error("face {face} names vertex {vertex}, but there are only {count} vertices")]
    BadIndex {
        face: usize,
        vertex: u32,
        count: usize,
    },
    #[error("face {0} has fewer than 3 vertices")]
    ShortFace(usize),
    #[error(
        "the faces do not close a solid: edge {0}–{1} is not shared by exactly two faces in opposite directions"
    )]
    NotClosed(u32, u32),
    #[error(
        "the shape is not convex (or a face is not counter-clockwise seen from outside): vertex {vertex} lies \
         {distance:.3e} outside the plane of face {face}"
    )]
    NotConvex {
        face: usize,
        vertex: usize,
        distance: f64,
    },
}

/// A convex polyhedron (see the module doc).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Polyhedron {
    pub vertices: Vec<[f64; 3]>,
    /// Convex polygons, counter-clockwise seen from outside.
    pub faces: Vec<Vec<u32>>,
}

/// Volume, centroid and second-moment tensor about the centroid of a uniform solid of density 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MassProperties {
    /// µm³ (or body units³).
    pub volume: f64,
    pub centroid: [f64; 3],
    /// ∫ (x − x̄)(x − x̄)ᵀ dV.
    pub second_moment: [[f64; 3]; 3],
}

impl MassProperties {
    /// The inertia tensor about the centroid for density 1: tr(C̄)·1 − C̄.
    pub fn inertia(&self) -> [[f64; 3]; 3] {
        let c = self.second_moment;
        let tr = c[0][0] + c[1][1] + c[2][2];
        let mut i = [[0.0; 3]; 3];
        for (a, row) in i.iter_mut().enumerate() {
            for (b, v) in row.iter_mut().enumerate() {
                *v = if a == b { tr } else { 0.0 } - c[a][b];
            }
        }
        i
    }
}

fn v(p: [f64; 3]) -> DVec3 {
    DVec3::from_array(p)
}

/// Relative tolerance of the plane tests, against the polyhedron's extent.
const PLANE_TOLERANCE: f64 = 1e-7;

impl Polyhedron {
    /// The convex hull of `points` (at least 4, not all coplanar), its coplanar triangles merged.
    pub fn hull(points: &[[f64; 3]]) -> Result<Polyhedron, PolyhedronError> {
        if points.len() < 4 {
            return Err(PolyhedronError::TooFewVertices(points.len()));
        }
        if let Some(p) = points.iter().find(|p| p.iter().any(|x| !x.is_finite())) {
            return Err(PolyhedronError::NotFinite(*p));
        }
        // parry's quickhull is single precision: centre and scale the points to unit extent first, and map
        // its vertices back to the nearest input point so that the hull keeps the input's f64 coordinates.
        let lo = points.iter().fold(DVec3::INFINITY, |a, &p| a.min(v(p)));
        let hi = points.iter().fold(DVec3::NEG_INFINITY, |a, &p| a.max(v(p)));
        let mid = 0.5 * (lo + hi);
        let scale = (hi - lo).max_element();
        if scale <= 0.0 {
            return Err(PolyhedronError::Degenerate);
        }
        let unit: Vec<parry3d::math::Vector> = points
            .iter()
            .map(|&p| ((v(p) - mid) / scale).as_vec3())
            .collect();
        let (hull_vertices, triangles) = parry3d::transformation::try_convex_hull(&unit)
            .map_err(|_| PolyhedronError::Degenerate)?;
        if triangles.len() < 4 {
            return Err(PolyhedronError::Degenerate);
        }
        let original: Vec<usize> = hull_vertices
            .iter()
            .map(|h| {
                (0..unit.len())
                    .min_by(|&a, &b| {
                        unit[a]
                            .distance_squared(*h)
                            .total_cmp(&unit[b].distance_squared(*h))
                    })
                    .expect("points are not empty")
            })
            .collect();
        let vertices: Vec<[f64; 3]> = original.iter().map(|&i| points[i]).collect();
        let faces = merge_coplanar(&vertices, &triangles);
        let p = Polyhedron { vertices, faces };
        if p.mass_properties().volume <= PLANE_TOLERANCE * scale.powi(3) {
            return Err(PolyhedronError::Degenerate);
        }
        Ok(p)
    }

    /// A polyhedron from its vertices and faces (a file's), checked: indices in range, every edge shared
    /// by two faces in opposite directions, every vertex on the inner side of every face's plane, and a
    /// positive volume.
    pub fn from_faces(
        vertices: Vec<[f64; 3]>,
        faces: Vec<Vec<u32>>,
    ) -> Result<Polyhedron, PolyhedronError> {
        if vertices.len() < 4 {
            return Err(PolyhedronError::TooFewVertices(vertices.len()));
        }
        if let Some(p) = vertices.iter().find(|p| p.iter().any(|x| !x.is_finite())) {
            return Err(PolyhedronError::NotFinite(*p));
        }
        let mut edges = std::collections::HashMap::new();
        for (f, face) in faces.iter().enumerate() {
            if face.len() < 3 {
                return Err(PolyhedronError::ShortFace(f));
            }
            for (k, &a) in face.iter().enumerate() {
                if a as usize >= vertices.len() {
                    return Err(PolyhedronError::BadIndex {
                        face: f,
                        vertex: a,
                        count: vertices.len(),
                    });
                }
                let b = face[(k + 1) % face.len()];
                *edges.entry((a, b)).or_insert(0) += 1;
            }
        }
        for (&(a, b), &n) in &edges {
            if n != 1 || edges.get(&(b, a)) != Some(&1) {
                return Err(PolyhedronError::NotClosed(a.min(b), a.max(b)));
            }
        }
        let p = Polyhedron { vertices, faces };
        let extent = p.extent();
        for (f, face) in p.faces.iter().enumerate() {
            let (n, p0) = p.face_plane(face);
            for (k, &q) in p.vertices.iter().enumerate() {
                let d = n.dot(v(q) - p0);
                if d > PLANE_TOLERANCE * extent {
                    return Err(PolyhedronError::NotConvex {
                        face: f,
                        vertex: k,
                        distance: d,
                    });
                }
            }
        }
        if p.mass_properties().volume <= PLANE_TOLERANCE * extent.powi(3) {
            return Err(PolyhedronError::Degenerate);
        }
        Ok(p)
    }

    /// The largest edge of the bounding box.
    fn extent(&self) -> f64 {
        let lo = self
            .vertices
            .iter()
            .fold(DVec3::INFINITY, |a, &p| a.min(v(p)));
        let hi = self
            .vertices
            .iter()
            .fold(DVec3::NEG_INFINITY, |a, &p| a.max(v(p)));
        (hi - lo).max_element()
    }

    /// The unit outward normal of a face (Newell's method, robust for nearly degenerate polygons) and its
    /// vertex mean.
    fn face_plane(&self, face: &[u32]) -> (DVec3, DVec3) {
        let mut n = DVec3::ZERO;
        let mut mean = DVec3::ZERO;
        for (k, &a) in face.iter().enumerate() {
            let p = v(self.vertices[a as usize]);
            let q = v(self.vertices[face[(k + 1) % face.len()] as usize]);
            n += p.cross(q);
            mean += p;
        }
        (n.normalize_or_zero(), mean / face.len() as f64)
    }

    /// The plane n·x = d of every face, in the faces' order: n the unit outward normal, d its offset (the
    /// polyhedron is the points with n·x ≤ d for every face, a convex body being the intersection of its
    /// faces' half-spaces).
    pub fn face_planes(&self) -> Vec<([f64; 3], f64)> {
        face_planes(&self.vertices, &self.faces)
    }

    /// Volume, centroid and second moment about the centroid (density 1; see the module doc).
    pub fn mass_properties(&self) -> MassProperties {
        let c0 =
            self.vertices.iter().fold(DVec3::ZERO, |a, &p| a + v(p)) / self.vertices.len() as f64;
        let (mut vol, mut first, mut second) = (0.0, DVec3::ZERO, DMat3::ZERO);
        for face in &self.faces {
            let p0 = v(self.vertices[face[0] as usize]) - c0;
            for k in 1..face.len() - 1 {
                let a = p0;
                let b = v(self.vertices[face[k] as usize]) - c0;
                let c = v(self.vertices[face[k + 1] as usize]) - c0;
                let d = a.dot(b.cross(c));
                let s = a + b + c;
                vol += d / 6.0;
                first += d / 24.0 * s;
                let outer = |x: DVec3| DMat3::from_cols(x * x.x, x * x.y, x * x.z);
                second += (d / 120.0) * (outer(a) + outer(b) + outer(c) + outer(s));
            }
        }
        let centroid = first / vol;
        // Parallel-axis shift from c0 to the centroid: C̄ = C − V·x̄ x̄ᵀ.
        let about = second
            - vol
                * DMat3::from_cols(
                    centroid * centroid.x,
                    centroid * centroid.y,
                    centroid * centroid.z,
                );
        MassProperties {
            volume: vol,
            centroid: (centroid + c0).to_array(),
            second_moment: about.transpose().to_cols_array_2d(),
        }
    }

    /// Surface area (sum of the face polygons' areas).
    pub fn surface_area(&self) -> f64 {
        self.faces
            .iter()
            .map(|face| {
                let mut n = DVec3::ZERO;
                for (k, &a) in face.iter().enumerate() {
                    n += v(self.vertices[a as usize])
                        .cross(v(self.vertices[face[(k + 1) % face.len()] as usize]));
                }
                0.5 * n.length()
            })
            .sum()
    }

    /// The polyhedron in its body frame (see the module doc): centroid at the origin, volume π/6, principal
    /// axes of decreasing second moment along x, y, z.
    pub fn normalised(&self) -> Polyhedron {
        let m = self.mass_properties();
        let scale = (PI / 6.0 / m.volume).cbrt();
        let eig = DSymmetricEigen3::new(DMat3::from_cols_array_2d(&m.second_moment));
        let mut order = [0usize, 1, 2];
        let ev = eig.eigenvalues.to_array();
        order.sort_by(|&a, &b| ev[b].total_cmp(&ev[a]));
        let mut axes = order.map(|k| eig.eigenvectors.col(k).normalize());
        // A right-handed frame, and each axis pointing to the side with the farther vertex, so that the
        // frame does not depend on the eigen solver's signs.
        for axis in axes.iter_mut().take(2) {
            let reach = |s: f64| {
                self.vertices
                    .iter()
                    .map(|&p| s * axis.dot(v(p) - v(m.centroid)))
                    .fold(f64::NEG_INFINITY, f64::max)
            };
            if reach(-1.0) > reach(1.0) {
                *axis = -*axis;
            }
        }
        axes[2] = axes[0].cross(axes[1]).normalize();
        let vertices = self
            .vertices
            .iter()
            .map(|&p| {
                let d = (v(p) - v(m.centroid)) * scale;
                [axes[0].dot(d), axes[1].dot(d), axes[2].dot(d)]
            })
            .collect();
        Polyhedron {
            vertices,
            faces: self.faces.clone(),
        }
    }

    /// The world vertices of a body-frame polyhedron placed at `center` (µm) with equivalent-volume radius
    /// `radius` (µm) and orientation `q` = [w, x, y, z]: center + 2r·R(q)·v.
    pub fn world_vertices(&self, center: [f64; 3], radius: f64, q: [f64; 4]) -> Vec<[f64; 3]> {
        let rot = quat(q);
        self.vertices
            .iter()
            .map(|&p| (v(center) + 2.0 * radius * (rot * v(p))).to_array())
            .collect()
    }
}

/// The unit quaternion [w, x, y, z] as glam's (x, y, z, w), normalised.
pub fn quat(q: [f64; 4]) -> DQuat {
    DQuat::from_xyzw(q[1], q[2], q[3], q[0]).normalize()
}

/// Merges the hull's triangles that lie in one plane into one polygon each, ordered counter-clockwise about
/// the outward normal.
fn merge_coplanar(vertices: &[[f64; 3]], triangles: &[[u32; 3]]) -> Vec<Vec<u32>> {
    let extent = {
        let lo = vertices.iter().fold(DVec3::INFINITY, |a, &p| a.min(v(p)));
        let hi = vertices
            .iter()
            .fold(DVec3::NEG_INFINITY, |a, &p| a.max(v(p)));
        (hi - lo).max_element()
    };
    let mut planes: Vec<(DVec3, f64, Vec<u32>)> = Vec::new();
    for t in triangles {
        let [a, b, c] = t.map(|i| v(vertices[i as usize]));
        let n = (b - a).cross(c - a).normalize_or_zero();
        if n == DVec3::ZERO {
            continue;
        }
        let off = n.dot(a);
        match planes
            .iter_mut()
            .find(|(m, o, _)| m.dot(n) > 1.0 - 1e-9 && (o - off).abs() <= PLANE_TOLERANCE * extent)
        {
            Some((_, _, ids)) => ids.extend_from_slice(t),
            None => planes.push((n, off, t.to_vec())),
        }
    }
    planes
        .into_iter()
        .map(|(n, _, mut ids)| {
            ids.sort_unstable();
            ids.dedup();
            let centre = ids
                .iter()
                .fold(DVec3::ZERO, |a, &i| a + v(vertices[i as usize]))
                / ids.len() as f64;
            let u = (v(vertices[ids[0] as usize]) - centre).normalize();
            let w = n.cross(u);
            let angle = |i: u32| {
                let d = v(vertices[i as usize]) - centre;
                d.dot(w).atan2(d.dot(u))
            };
            ids.sort_by(|&a, &b| angle(a).total_cmp(&angle(b)));
            ids
        })
        .collect()
}

/// The convex polygon in which the plane n·x = h cuts a convex polyhedron ([`plane_section`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Section {
    /// The polygon's corners in order (counter-clockwise about n), in the polyhedron's coordinates.
    pub vertices: Vec<[f64; 3]>,
    /// µm² (or body units²).
    pub area: f64,
    /// µm (or body units).
    pub perimeter: f64,
}

/// The plane n·x = h (n is normalised here) of a section or a slab boundary, with the signed distances of
/// the vertices from it.
fn distances(vertices: &[[f64; 3]], n: DVec3, h: f64) -> Vec<f64> {
    vertices.iter().map(|&p| n.dot(v(p)) - h).collect()
}

/// The unit normal of a section or slab; a zero or non-finite `n` is a caller's bug.
fn unit_normal(n: [f64; 3]) -> DVec3 {
    let u = v(n).normalize_or_zero();
    assert!(
        u != DVec3::ZERO,
        "a section plane needs a non-zero, finite normal, got {n:?}"
    );
    u
}

/// The section of the convex polyhedron (`vertices` in world coordinates, e.g.
/// [`Polyhedron::world_vertices`], and its `faces`) by the plane n·x = h: the points where the plane crosses
/// the edges (and the vertices that lie on it), ordered by angle about their mean in the plane. None when
/// the plane misses the polyhedron or only touches it (fewer than three distinct points, or no area).
pub fn plane_section(
    vertices: &[[f64; 3]],
    faces: &[Vec<u32>],
    n: [f64; 3],
    h: f64,
) -> Option<Section> {
    let n = unit_normal(n);
    let d = distances(vertices, n, h);
    let mut points: Vec<DVec3> = Vec::new();
    for (k, &dk) in d.iter().enumerate() {
        if dk == 0.0 {
            points.push(v(vertices[k]));
        }
    }
    for face in faces {
        for (k, &a) in face.iter().enumerate() {
            let b = face[(k + 1) % face.len()];
            // Each edge once (the faces run both ways along it), crossed strictly.
            let (da, db) = (d[a as usize], d[b as usize]);
            if a < b && ((da < 0.0 && db > 0.0) || (da > 0.0 && db < 0.0)) {
                let t = da / (da - db);
                points.push(v(vertices[a as usize]).lerp(v(vertices[b as usize]), t));
            }
        }
    }
    if points.len() < 3 {
        return None;
    }
    let centre = points.iter().fold(DVec3::ZERO, |a, &p| a + p) / points.len() as f64;
    let u = n.any_orthonormal_vector();
    let w = n.cross(u);
    let angle = |p: &DVec3| (*p - centre).dot(w).atan2((*p - centre).dot(u));
    points.sort_by(|a, b| angle(a).total_cmp(&angle(b)));
    let mut area_vector = DVec3::ZERO;
    let mut perimeter = 0.0;
    for (k, &p) in points.iter().enumerate() {
        let q = points[(k + 1) % points.len()];
        area_vector += (p - centre).cross(q - centre);
        perimeter += p.distance(q);
    }
    let area = 0.5 * area_vector.dot(n);
    (area > 0.0).then(|| Section {
        vertices: points.iter().map(|p| p.to_array()).collect(),
        area,
        perimeter,
    })
}

/// The part of the polygon `points` whose signed distances `d` are ≤ 0 (Sutherland–Hodgman against one plane).
fn clip_below(points: &[DVec3], d: &[f64]) -> Vec<DVec3> {
    let mut out = Vec::new();
    for k in 0..points.len() {
        let j = (k + 1) % points.len();
        let (p, q, dp, dq) = (points[k], points[j], d[k], d[j]);
        if dp <= 0.0 {
            out.push(p);
        }
        if (dp < 0.0 && dq > 0.0) || (dp > 0.0 && dq < 0.0) {
            out.push(p.lerp(q, dp / (dp - dq)));
        }
    }
    out
}

/// The faces of a polyhedron (`vertices`, `faces`) with a non-zero area: each face's points, its area
/// vector (the outward normal times the area, [`area_vector`]) and that area.
fn faces_with_area<'a>(
    vertices: &'a [[f64; 3]],
    faces: &'a [Vec<u32>],
) -> impl Iterator<Item = (Vec<DVec3>, DVec3, f64)> + 'a {
    faces.iter().filter_map(move |face| {
        let pts: Vec<DVec3> = face.iter().map(|&i| v(vertices[i as usize])).collect();
        let whole = area_vector(&pts);
        let len = whole.length();
        (len > 0.0).then_some((pts, whole, len))
    })
}

/// The polygon's area vector ½ Σ pₖ × pₖ₊₁ (its area times its unit normal).
fn area_vector(points: &[DVec3]) -> DVec3 {
    let mut a = DVec3::ZERO;
    for (k, &p) in points.iter().enumerate() {
        a += p.cross(points[(k + 1) % points.len()]);
    }
    0.5 * a
}

/// The volume of the convex polyhedron below the plane, {n·x ≤ h}: each face clipped to the half-space
/// and the fan of tetrahedra from a point c on the plane, V = Σ (1/6) (a−c)·((b−c)×(e−c)) over the clipped
/// faces' triangles; the cap, which lies in the plane through c, adds nothing.
fn volume_below(vertices: &[[f64; 3]], faces: &[Vec<u32>], n: DVec3, h: f64) -> f64 {
    let d = distances(vertices, n, h);
    if d.iter().all(|&x| x >= 0.0) {
        return 0.0;
    }
    let mean = vertices.iter().fold(DVec3::ZERO, |a, &p| a + v(p)) / vertices.len() as f64;
    let c = mean - (n.dot(mean) - h) * n;
    let mut vol = 0.0;
    for face in faces {
        let pts: Vec<DVec3> = face.iter().map(|&i| v(vertices[i as usize]) - c).collect();
        let dist: Vec<f64> = face.iter().map(|&i| d[i as usize]).collect();
        let clipped = clip_below(&pts, &dist);
        for k in 1..clipped.len().saturating_sub(1) {
            vol += clipped[0].dot(clipped[k].cross(clipped[k + 1])) / 6.0;
        }
    }
    vol
}

/// The exact volume of the convex polyhedron (`vertices` in world coordinates and its `faces`) inside the
/// slab lo ≤ n·x ≤ hi: V(hi) − V(lo), V(h) the volume below the plane n·x = h. Slabs that tile a range
/// covering the polyhedron sum to its volume (up to rounding).
pub fn slab_volume(
    vertices: &[[f64; 3]],
    faces: &[Vec<u32>],
    n: [f64; 3],
    lo: f64,
    hi: f64,
) -> f64 {
    let n = unit_normal(n);
    if hi <= lo {
        return 0.0;
    }
    volume_below(vertices, faces, n, hi) - volume_below(vertices, faces, n, lo)
}

/// The exact surface area of the convex polyhedron (`vertices` in world coordinates and its `faces`)
/// inside the slab lo ≤ n·x < hi: each face clipped to the slab. A face parallel to the slab lies at one
/// height c and counts whole when lo ≤ c < hi, so that slabs tiling a range covering the polyhedron sum
/// to its whole surface even when a face lies in a slab boundary.
pub fn slab_surface(
    vertices: &[[f64; 3]],
    faces: &[Vec<u32>],
    n: [f64; 3],
    lo: f64,
    hi: f64,
) -> f64 {
    let n = unit_normal(n);
    if hi <= lo {
        return 0.0;
    }
    let mut area = 0.0;
    for (pts, whole, len) in faces_with_area(vertices, faces) {
        if whole.dot(n).abs() >= len * (1.0 - 1e-12) {
            let c = pts.iter().map(|p| n.dot(*p)).sum::<f64>() / pts.len() as f64;
            if lo <= c && c < hi {
                area += len;
            }
            continue;
        }
        let above: Vec<f64> = pts.iter().map(|p| lo - n.dot(*p)).collect();
        let pts = clip_below(&pts, &above);
        let below: Vec<f64> = pts.iter().map(|p| n.dot(*p) - hi).collect();
        let pts = clip_below(&pts, &below);
        if pts.len() >= 3 {
            area += area_vector(&pts).length();
        }
    }
    area
}

/// The half-space {x_k ≤ bound} (`below`) or {x_k ≥ bound}: the signed distances of `points` out of it.
fn beyond(points: &[DVec3], k: usize, bound: f64, below: bool) -> Vec<f64> {
    points
        .iter()
        .map(|p| if below { p[k] - bound } else { bound - p[k] })
        .collect()
}

/// `points` clipped to the box lo ≤ x ≤ hi along every axis but `skip` (Sutherland–Hodgman).
fn clip_to_box(mut points: Vec<DVec3>, lo: DVec3, hi: DVec3, skip: Option<usize>) -> Vec<DVec3> {
    for k in (0..3).filter(|k| Some(*k) != skip) {
        for (bound, below) in [(lo[k], false), (hi[k], true)] {
            if points.len() < 3 {
                return Vec::new();
            }
            let d = beyond(&points, k, bound, below);
            points = clip_below(&points, &d);
        }
    }
    if points.len() < 3 { Vec::new() } else { points }
}

/// The exact volume and surface area of the convex polyhedron (`vertices` in world coordinates and its
/// `faces`) inside the axis-aligned box lo ≤ x ≤ hi: the slab lo_a ≤ x_a < hi_a along `axis` within the
/// window of the other two axes.
///
/// The surface is each face clipped to the box (Sutherland–Hodgman); a face normal to `axis` lies at one
/// height c and counts when lo_a ≤ c < hi_a (as in [`slab_surface`], so that slabs tiling the axis count
/// it once). The volume follows from the divergence theorem, V = ⅓ ∮ (x − lo)·n dA over the boundary of
/// the clipped solid: each clipped face adds ⅓ (p − lo)·n A (constant over the plane of the face), the caps
/// cut by the box's low faces add nothing ((x − lo)·n = 0 there), and the cap cut by a high face x_k = hi_k
/// adds ⅓ (hi_k − lo_k) A_k, A_k the area of the section by that plane ([`plane_section`]) clipped to the
/// box's other four faces. A cap exists only where the body reaches beyond the face; a face of the body
/// lying in a box face is then clipped whole and its term cancels the cap's.
pub fn box_volume_surface(
    vertices: &[[f64; 3]],
    faces: &[Vec<u32>],
    lo: [f64; 3],
    hi: [f64; 3],
    axis: usize,
) -> (f64, f64) {
    let (lo, hi) = (v(lo), v(hi));
    if (0..3).any(|k| hi[k] <= lo[k]) {
        return (0.0, 0.0);
    }
    let (mut volume, mut surface) = (0.0, 0.0);
    for (pts, whole, len) in faces_with_area(vertices, faces) {
        let n = whole / len;
        let clipped = clip_to_box(pts.clone(), lo, hi, None);
        if !clipped.is_empty() {
            volume += (clipped[0] - lo).dot(n) * area_vector(&clipped).dot(n) / 3.0;
        }
        if n[axis].abs() >= 1.0 - 1e-12 {
            let c = pts.iter().map(|p| p[axis]).sum::<f64>() / pts.len() as f64;
            if lo[axis] <= c && c < hi[axis] {
                let lateral = clip_to_box(pts, lo, hi, Some(axis));
                if !lateral.is_empty() {
                    surface += area_vector(&lateral).length();
                }
            }
        } else if !clipped.is_empty() {
            surface += area_vector(&clipped).length();
        }
    }
    for k in 0..3 {
        if vertices.iter().all(|p| p[k] <= hi[k]) {
            continue;
        }
        let mut e = [0.0; 3];
        e[k] = 1.0;
        if let Some(cap) = plane_section(vertices, faces, e, hi[k]) {
            let mut pts: Vec<DVec3> = cap.vertices.iter().map(|&p| v(p)).collect();
            for p in &mut pts {
                p[k] = hi[k];
            }
            let cap = clip_to_box(pts, lo, hi, Some(k));
            if !cap.is_empty() {
                volume += (hi[k] - lo[k]) * area_vector(&cap).dot(DVec3::from_array(e)).abs() / 3.0;
            }
        }
    }
    (volume, surface)
}

/// The planes of the faces of a convex polyhedron (`vertices` in world coordinates and its `faces`): for
/// each face its outward unit normal n and offset c, the body being {x : n·x ≤ c for every face}.
pub fn face_planes(vertices: &[[f64; 3]], faces: &[Vec<u32>]) -> Vec<([f64; 3], f64)> {
    faces_with_area(vertices, faces)
        .map(|(pts, whole, len)| {
            let n = whole / len;
            let centre = pts.iter().fold(DVec3::ZERO, |a, &p| a + p) / pts.len() as f64;
            (n.to_array(), n.dot(centre))
        })
        .collect()
}

/// The interval of t where the line x = origin + t·e_axis runs inside the convex body of the `planes`
/// ([`face_planes`]): None when it misses the body.
pub fn axis_chord(planes: &[([f64; 3], f64)], origin: [f64; 3], axis: usize) -> Option<(f64, f64)> {
    let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
    for (n, c) in planes {
        let room = c - v(*n).dot(v(origin));
        let a = n[axis];
        if a > 0.0 {
            t1 = t1.min(room / a);
        } else if a < 0.0 {
            t0 = t0.max(room / a);
        } else if room < 0.0 {
            return None;
        }
    }
    (t1 > t0).then_some((t0, t1))
}

impl Polyhedron {
    /// The mean caliper diameter b̄ (the mean width over isotropic directions) of the convex polyhedron:
    /// b̄ = M/(2π) with the integral of mean curvature M = ½ Σ_edges ℓₑ (π − θₑ), θₑ the interior dihedral
    /// angle at edge e (π − θₑ is the angle between its two faces' outward normals), so
    /// b̄ = (1/4π) Σ ℓₑ (π − θₑ) (Santaló 1976, Integral Geometry and Geometric Probability, §13.6; the
    /// unit cube: 12 · π/2 / 4π = 3/2). By Crofton's and Cauchy's formulas the mean area of the sections by
    /// isotropic uniform random planes that hit the body is V/b̄.
    pub fn mean_caliper_diameter(&self) -> f64 {
        let normals: Vec<DVec3> = self.faces.iter().map(|f| self.face_plane(f).0).collect();
        let mut edge_face = std::collections::HashMap::new();
        for (f, face) in self.faces.iter().enumerate() {
            for (k, &a) in face.iter().enumerate() {
                edge_face.insert((a, face[(k + 1) % face.len()]), f);
            }
        }
        // In the faces' order, so that the sum is the same bit for bit on every run.
        let mut sum = 0.0;
        for (f, face) in self.faces.iter().enumerate() {
            for (k, &a) in face.iter().enumerate() {
                let b = face[(k + 1) % face.len()];
                if a < b
                    && let Some(&g) = edge_face.get(&(b, a))
                {
                    let len = v(self.vertices[a as usize]).distance(v(self.vertices[b as usize]));
                    sum += len * normals[f].dot(normals[g]).clamp(-1.0, 1.0).acos();
                }
            }
        }
        sum / (4.0 * PI)
    }
}

/// The cube normalised to the body frame (volume π/6) and its half-edge per unit equivalent radius,
/// e = (π/6)^(1/3) (a cube of equivalent radius r has half-edge e·r): a test body with exact answers.
#[cfg(test)]
pub fn normalised_cube() -> (Polyhedron, f64) {
    let mut points = Vec::new();
    for x in [-1.0, 1.0] {
        for y in [-1.0, 1.0] {
            for z in [-1.0, 1.0] {
                points.push([x, y, z]);
            }
        }
    }
    let cube = Polyhedron::hull(&points).unwrap().normalised();
    (cube, (std::f64::consts::PI / 6.0).cbrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube(edge: f64) -> Vec<[f64; 3]> {
        let mut p = Vec::new();
        for i in 0..8 {
            p.push([0, 1, 2].map(|k| if i >> k & 1 == 1 { edge } else { 0.0 }));
        }
        p
    }

    #[test]
    fn cube_hull_has_six_square_faces_and_exact_mass_properties() {
        let p = Polyhedron::hull(&cube(2.0)).unwrap();
        assert_eq!(p.vertices.len(), 8);
        assert_eq!(p.faces.len(), 6);
        assert!(p.faces.iter().all(|f| f.len() == 4));
        let m = p.mass_properties();
        assert!((m.volume - 8.0).abs() < 1e-12);
        for k in 0..3 {
            assert!((m.centroid[k] - 1.0).abs() < 1e-12);
        }
        // A cube of edge a about its centre: ∫x² dV = a⁵/12; I = a⁵/6 on the diagonal (M a²/6, M = a³).
        let i = m.inertia();
        for (a, row) in i.iter().enumerate() {
            for (b, value) in row.iter().enumerate() {
                let want = if a == b { 32.0 / 6.0 } else { 0.0 };
                assert!((value - want).abs() < 1e-9, "{a}{b}: {value}");
            }
        }
        assert!((p.surface_area() - 24.0).abs() < 1e-12);
        // The merged faces are counter-clockwise: reading them back passes the closure and convexity checks.
        Polyhedron::from_faces(p.vertices.clone(), p.faces.clone()).unwrap();
    }

    #[test]
    fn tetrahedron_mass_properties_are_exact() {
        // The corner tetrahedron of the unit cube: V = 1/6, centroid (1/4, 1/4, 1/4), and about the origin
        // ∫x² dV = 1/60, ∫xy dV = 1/120 (Tonon 2004).
        let t = Polyhedron::hull(&[[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
            .unwrap();
        let m = t.mass_properties();
        assert!((m.volume - 1.0 / 6.0).abs() < 1e-12);
        assert!(m.centroid.iter().all(|c| (c - 0.25).abs() < 1e-12));
        let shift = m.volume * 0.25 * 0.25;
        assert!((m.second_moment[0][0] + shift - 1.0 / 60.0).abs() < 1e-12);
        assert!((m.second_moment[0][1] + shift - 1.0 / 120.0).abs() < 1e-12);
    }

    #[test]
    fn interior_points_are_dropped_and_input_coordinates_kept() {
        let mut pts = cube(1e-3);
        pts.push([5e-4, 5e-4, 5e-4]);
        pts.push([1e-4, 2e-4, 3e-4]);
        let p = Polyhedron::hull(&pts).unwrap();
        assert_eq!(p.vertices.len(), 8);
        assert!(p.vertices.iter().all(|q| cube(1e-3).contains(q)));
    }

    #[test]
    fn normalised_box_has_unit_equivalent_diameter_and_sorted_axes() {
        // A 4 × 2 × 1 box, tilted: the body frame puts 4 along x and 1 along z.
        let rot = DQuat::from_euler(glamx::EulerRot::XYZ, 0.3, -0.7, 1.1);
        let pts: Vec<[f64; 3]> = cube(1.0)
            .into_iter()
            .map(|p| {
                (rot * DVec3::new(4.0 * p[0], 2.0 * p[1], p[2]) + DVec3::splat(7.0)).to_array()
            })
            .collect();
        let n = Polyhedron::hull(&pts).unwrap().normalised();
        let m = n.mass_properties();
        assert!((m.volume - PI / 6.0).abs() < 1e-12);
        assert!(m.centroid.iter().all(|c| c.abs() < 1e-12));
        let s = (PI / 6.0 / 8.0).cbrt();
        for (k, want) in [4.0, 2.0, 1.0].into_iter().enumerate() {
            let hi = n
                .vertices
                .iter()
                .map(|p| p[k])
                .fold(f64::NEG_INFINITY, f64::max);
            assert!((hi - 0.5 * want * s).abs() < 1e-9, "axis {k}: {hi}");
        }
        // Off-diagonal second moments vanish in the principal frame.
        assert!(m.second_moment[0][1].abs() < 1e-12 && m.second_moment[1][2].abs() < 1e-12);
    }

    #[test]
    fn world_vertices_scale_by_the_diameter_and_rotate() {
        let p = Polyhedron {
            vertices: vec![[0.5, 0.0, 0.0]],
            faces: vec![],
        };
        // A quarter turn about z takes x to y.
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let w = p.world_vertices([1.0, 2.0, 3.0], 2.0, [h, 0.0, 0.0, h]);
        let want = [1.0, 4.0, 3.0];
        assert!(
            (0..3).all(|k| (w[0][k] - want[k]).abs() < 1e-12),
            "{:?}",
            w[0]
        );
    }

    #[test]
    fn bad_vertex_sets_and_faces_are_refused_by_name() {
        assert_eq!(
            Polyhedron::hull(&cube(1.0)[..3]),
            Err(PolyhedronError::TooFewVertices(3))
        );
        let flat: Vec<[f64; 3]> = cube(1.0).into_iter().map(|p| [p[0], p[1], 0.0]).collect();
        assert_eq!(Polyhedron::hull(&flat), Err(PolyhedronError::Degenerate));
        let mut nan = cube(1.0);
        nan[2][1] = f64::NAN;
        assert!(matches!(
            Polyhedron::hull(&nan),
            Err(PolyhedronError::NotFinite(_))
        ));
        let c = Polyhedron::hull(&cube(1.0)).unwrap();
        // One face reversed: its edges are no longer paired.
        let mut faces = c.faces.clone();
        faces[0].reverse();
        assert!(matches!(
            Polyhedron::from_faces(c.vertices.clone(), faces),
            Err(PolyhedronError::NotClosed(..))
        ));
        // A dent: one vertex pushed into the cube keeps the faces closed but not convex.
        let mut dented = c.vertices.clone();
        let k = dented.iter().position(|p| *p == [1.0, 1.0, 1.0]).unwrap();
        dented[k] = [0.6, 0.6, 0.6];
        assert!(matches!(
            Polyhedron::from_faces(dented, c.faces.clone()),
            Err(PolyhedronError::NotConvex { .. })
        ));
        let mut bad = c.faces.clone();
        bad[1][0] = 99;
        assert!(matches!(
            Polyhedron::from_faces(c.vertices.clone(), bad),
            Err(PolyhedronError::BadIndex { vertex: 99, .. })
        ));
    }

    /// The vertices of `c` (the unit cube [0, 1]³) turned 45° about the z axis through its centre, centred
    /// on the z axis, and shifted by `dz` along it.
    fn turned_about_z(c: &Polyhedron, dz: f64) -> Vec<[f64; 3]> {
        let h = std::f64::consts::FRAC_1_SQRT_2;
        c.vertices
            .iter()
            .map(|p| {
                let (x, y) = (p[0] - 0.5, p[1] - 0.5);
                [h * (x - y), h * (x + y), p[2] + dz]
            })
            .collect()
    }

    fn unit_cube() -> Polyhedron {
        Polyhedron::hull(&cube(1.0)).unwrap()
    }

    fn corner_tetrahedron() -> Polyhedron {
        Polyhedron::hull(&[[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]).unwrap()
    }

    #[test]
    fn the_face_planes_of_the_unit_cube_and_the_corner_tetrahedron() {
        // The cube [0, 1]³: the six planes ±x_k = 1 or 0, four vertices on each, none beyond.
        let c = unit_cube();
        let planes = c.face_planes();
        assert_eq!(planes.len(), 6);
        for (n, d) in &planes {
            let k = (0..3).find(|&k| n[k].abs() > 0.5).unwrap();
            assert!((n[k].abs() - 1.0).abs() < 1e-12);
            assert!((d - if n[k] > 0.0 { 1.0 } else { 0.0 }).abs() < 1e-12);
            let on = c.vertices.iter().map(|&p| v(p).dot(v(*n)) - d);
            assert!(on.clone().all(|x| x < 1e-12));
            assert_eq!(on.filter(|x| x.abs() < 1e-12).count(), 4);
        }
        // The corner tetrahedron's slanted face: x + y + z = 1, n = (1, 1, 1)/√3, d = 1/√3.
        let t = corner_tetrahedron().face_planes();
        let slanted = t.iter().find(|(n, _)| n.iter().all(|&x| x > 0.0)).unwrap();
        assert!((slanted.1 - 1.0 / 3f64.sqrt()).abs() < 1e-12);
        assert!(
            slanted
                .0
                .iter()
                .all(|&x| (x - 1.0 / 3f64.sqrt()).abs() < 1e-12)
        );
    }

    #[test]
    fn sections_of_the_cube_are_squares_triangles_and_the_hexagon() {
        let c = unit_cube();
        let s = plane_section(&c.vertices, &c.faces, [0.0, 0.0, 2.0], 0.3).unwrap();
        assert_eq!(s.vertices.len(), 4);
        assert!((s.area - 1.0).abs() < 1e-12 && (s.perimeter - 4.0).abs() < 1e-12);
        // Normal to a body diagonal, x + y + z = t: a triangle of side t√2 for t < 1, the regular hexagon
        // of side √2/2 at t = 3/2.
        let n = [1.0, 1.0, 1.0];
        let t = 0.6;
        let s = plane_section(&c.vertices, &c.faces, n, t / 3f64.sqrt()).unwrap();
        assert_eq!(s.vertices.len(), 3);
        assert!(
            (s.area - 3f64.sqrt() / 2.0 * t * t).abs() < 1e-12,
            "{}",
            s.area
        );
        assert!((s.perimeter - 3.0 * 2f64.sqrt() * t).abs() < 1e-12);
        let s = plane_section(&c.vertices, &c.faces, n, 1.5 / 3f64.sqrt()).unwrap();
        assert_eq!(s.vertices.len(), 6);
        assert!((s.area - 3.0 * 3f64.sqrt() / 4.0).abs() < 1e-12);
        assert!((s.perimeter - 3.0 * 2f64.sqrt()).abs() < 1e-12);
        // Through a vertex only, or missing: no section.
        assert!(plane_section(&c.vertices, &c.faces, n, 0.0).is_none());
        assert!(plane_section(&c.vertices, &c.faces, n, 2.0).is_none());
    }

    #[test]
    fn slabs_of_the_cube_and_the_tetrahedron_match_their_closed_forms() {
        let c = unit_cube();
        // Along a body diagonal, the volume below x + y + z = t: t³/6, (t³ − 3(t − 1)³)/6, 1 − (3 − t)³/6.
        let below = |t: f64| match t {
            t if t <= 1.0 => t.powi(3) / 6.0,
            t if t <= 2.0 => (t.powi(3) - 3.0 * (t - 1.0).powi(3)) / 6.0,
            t => 1.0 - (3.0 - t).powi(3) / 6.0,
        };
        let s3 = 3f64.sqrt();
        for (a, b) in [(0.2, 0.9), (0.5, 1.7), (1.2, 2.8), (0.0, 3.0)] {
            let got = slab_volume(&c.vertices, &c.faces, [1.0, 1.0, 1.0], a / s3, b / s3);
            assert!(
                (got - (below(b) - below(a))).abs() < 1e-12,
                "[{a}, {b}]: {got}"
            );
        }
        let got = slab_volume(&c.vertices, &c.faces, [0.0, 0.0, 1.0], 0.25, 0.7);
        assert!((got - 0.45).abs() < 1e-12);
        // The cube between z = 0.25 and 0.7: four side strips of 0.45 each.
        let got = slab_surface(&c.vertices, &c.faces, [0.0, 0.0, 1.0], 0.25, 0.7);
        assert!((got - 1.8).abs() < 1e-12);

        // The corner tetrahedron along z: below z = h, 1/6 − (1 − h)³/6; between lo and hi the two
        // upright faces give 2 ∫ (1 − z) dz and the slanted one √3 ((1 − lo)² − (1 − hi)²)/2.
        let t = corner_tetrahedron();
        let (lo, hi): (f64, f64) = (0.2, 0.55);
        let want_v = ((1.0 - lo).powi(3) - (1.0 - hi).powi(3)) / 6.0;
        let got = slab_volume(&t.vertices, &t.faces, [0.0, 0.0, 1.0], lo, hi);
        assert!((got - want_v).abs() < 1e-12, "{got} vs {want_v}");
        let strip = ((1.0 - lo).powi(2) - (1.0 - hi).powi(2)) / 2.0;
        let want_s = 2.0 * strip + s3 * strip;
        let got = slab_surface(&t.vertices, &t.faces, [0.0, 0.0, 1.0], lo, hi);
        assert!((got - want_s).abs() < 1e-12, "{got} vs {want_s}");
        // The base z = 0 lies in the boundary: it belongs to the slab above it, not to the one below.
        let base = slab_surface(&t.vertices, &t.faces, [0.0, 0.0, 1.0], 0.0, 1e-9);
        assert!((base - 0.5).abs() < 1e-6);
        assert_eq!(
            slab_surface(&t.vertices, &t.faces, [0.0, 0.0, 1.0], -1.0, 0.0),
            0.0
        );
    }

    /// A tilted, shifted irregular body: the hull of 40 points of a 3 : 2 : 1 ellipsoid.
    fn tilted_body() -> (Vec<[f64; 3]>, Polyhedron) {
        let rot = DQuat::from_euler(glamx::EulerRot::XYZ, 0.4, 1.3, -0.2);
        let pts: Vec<[f64; 3]> = (0..40)
            .map(|k| {
                let z = 1.0 - (2.0 * k as f64 + 1.0) / 40.0;
                let a = k as f64 * 2.399_963;
                let s = (1.0 - z * z).sqrt();
                (rot * DVec3::new(3.0 * s * a.cos(), 2.0 * s * a.sin(), z)
                    + DVec3::new(5.0, -2.0, 1.0))
                .to_array()
            })
            .collect();
        let p = Polyhedron::hull(&pts).unwrap();
        (pts, p)
    }

    #[test]
    fn cavalieri_the_section_areas_integrate_to_the_volume_and_slabs_tile_it() {
        let (_, p) = tilted_body();
        let volume = p.mass_properties().volume;
        let surface = p.surface_area();
        let n = [0.3, -0.5, 0.8];
        let u = DVec3::from_array(n).normalize();
        let hs: Vec<f64> = p
            .vertices
            .iter()
            .map(|&q| u.dot(DVec3::from_array(q)))
            .collect();
        let (lo, hi) = hs
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &h| {
                (a.min(h), b.max(h))
            });
        // Midpoint rule on A(h), piecewise quadratic: error O(Δh²).
        let steps = 4000;
        let dh = (hi - lo) / steps as f64;
        let integral: f64 = (0..steps)
            .map(|k| {
                plane_section(&p.vertices, &p.faces, n, lo + (k as f64 + 0.5) * dh)
                    .map_or(0.0, |s| s.area)
            })
            .sum::<f64>()
            * dh;
        println!(
            "Cavalieri: ∫A dh = {integral:.9}, V = {volume:.9}, relative error {:.1e}",
            integral / volume - 1.0
        );
        assert!(
            (integral / volume - 1.0).abs() < 1e-5,
            "∫A dh = {integral}, V = {volume}"
        );
        // Slabs of uneven widths from below the body to above it: volumes and surfaces sum to the whole.
        let cuts: Vec<f64> = (0..=13)
            .map(|k| lo - 0.1 + (hi - lo + 0.2) * (k as f64 / 13.0).powf(1.3))
            .collect();
        let (mut vs, mut ss) = (0.0, 0.0);
        for w in cuts.windows(2) {
            vs += slab_volume(&p.vertices, &p.faces, n, w[0], w[1]);
            ss += slab_surface(&p.vertices, &p.faces, n, w[0], w[1]);
        }
        assert!((vs - volume).abs() < 1e-12 * volume, "{vs} vs {volume}");
        assert!((ss - surface).abs() < 1e-12 * surface, "{ss} vs {surface}");
        // The cube tiled at its own faces' heights: each face counted once.
        let c = unit_cube();
        let total: f64 = [(0.0, 0.5), (0.5, 1.0), (1.0, 1.5)]
            .iter()
            .map(|&(a, b)| slab_surface(&c.vertices, &c.faces, [0.0, 0.0, 1.0], a, b))
            .sum();
        assert!((total - 6.0).abs() < 1e-12, "{total}");
    }

    #[test]
    fn the_part_of_a_body_inside_a_box_is_exact() {
        let c = unit_cube();
        // [0.25, 0.75] × [−1, 0.5] × [0.5, 2]: a 0.5 × 0.5 × 0.5 block; its surface on the cube is the
        // quarter squares of the faces y = 0 and z = 1 (the faces x = 0 and x = 1, normal to the slab axis,
        // lie outside [0.25, 0.75)).
        let (vol, surf) = box_volume_surface(
            &c.vertices,
            &c.faces,
            [0.25, -1.0, 0.5],
            [0.75, 0.5, 2.0],
            0,
        );
        assert!(
            (vol - 0.125).abs() < 1e-12 && (surf - 0.5).abs() < 1e-12,
            "{vol} {surf}"
        );
        // A face normal to the axis counts in the slab that starts at it, not in the one ending there.
        let (_, below) = box_volume_surface(&c.vertices, &c.faces, [-1.0; 3], [0.0, 2.0, 2.0], 0);
        let (_, above) =
            box_volume_surface(&c.vertices, &c.faces, [0.0, -1.0, -1.0], [0.5, 2.0, 2.0], 0);
        assert_eq!(below, 0.0);
        assert!((above - 3.0).abs() < 1e-12, "{above}");
        // The cube turned 45° about z, centred at the origin: the window y ≥ 0 holds half of it, and half of
        // its surface.
        let turned = turned_about_z(&c, -0.5);
        let (vol, surf) =
            box_volume_surface(&turned, &c.faces, [-1.0, 0.0, -1.0], [1.0, 1.0, 1.0], 2);
        assert!(
            (vol - 0.5).abs() < 1e-12 && (surf - 3.0).abs() < 1e-12,
            "{vol} {surf}"
        );
        // A tilted body cut by a grid of boxes (slabs along x, the window in quarters): the pieces sum to the
        // whole volume and surface, and with a window around the body each slab is [`slab_volume`]'s.
        let (_, p) = tilted_body();
        let (volume, surface) = (p.mass_properties().volume, p.surface_area());
        let (mut vs, mut ss) = (0.0, 0.0);
        for i in 0..9 {
            let (a, b) = (0.5 + i as f64, 1.5 + i as f64);
            for (y, z) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                let lo = [a, [-9.0, -2.1][y], [-9.0, 0.7][z]];
                let hi = [b, [-2.1, 9.0][y], [0.7, 9.0][z]];
                let (vol, surf) = box_volume_surface(&p.vertices, &p.faces, lo, hi, 0);
                vs += vol;
                ss += surf;
            }
            let (vol, surf) =
                box_volume_surface(&p.vertices, &p.faces, [a, -9.0, -9.0], [b, 9.0, 9.0], 0);
            let n = [1.0, 0.0, 0.0];
            assert!((vol - slab_volume(&p.vertices, &p.faces, n, a, b)).abs() < 1e-12 * volume);
            assert!((surf - slab_surface(&p.vertices, &p.faces, n, a, b)).abs() < 1e-12 * surface);
        }
        assert!((vs - volume).abs() < 1e-12 * volume, "{vs} vs {volume}");
        assert!((ss - surface).abs() < 1e-12 * surface, "{ss} vs {surface}");
    }

    #[test]
    fn lines_along_an_axis_cross_the_body_between_its_faces() {
        let c = unit_cube();
        let planes = face_planes(&c.vertices, &c.faces);
        assert_eq!(planes.len(), 6);
        let (a, b) = axis_chord(&planes, [0.0, 0.5, 0.25], 0).unwrap();
        assert!(a.abs() < 1e-12 && (b - 1.0).abs() < 1e-12);
        assert_eq!(axis_chord(&planes, [0.0, 1.5, 0.25], 0), None);
        // The cube turned 45° about z: along x through its centre, the diagonal √2 of the square.
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let turned = turned_about_z(&c, 0.0);
        let (a, b) = axis_chord(&face_planes(&turned, &c.faces), [0.0, 0.0, 0.5], 0).unwrap();
        assert!((a + h).abs() < 1e-12 && (b - h).abs() < 1e-12, "{a} {b}");
        // Off the centre by s: 2(h − s).
        let (a, b) = axis_chord(&face_planes(&turned, &c.faces), [0.0, 0.2, 0.5], 0).unwrap();
        assert!((b - a - 2.0 * (h - 0.2)).abs() < 1e-12);
    }

    #[test]
    fn mean_caliper_diameters_are_exact() {
        assert!((unit_cube().mean_caliper_diameter() - 1.5).abs() < 1e-12);
        // A box a × b × c: b̄ = (a + b + c)/2 (each edge's exterior angle is π/2).
        let b = Polyhedron::hull(
            &cube(1.0)
                .iter()
                .map(|p| [4.0 * p[0], 2.0 * p[1], p[2]])
                .collect::<Vec<_>>(),
        )
        .unwrap();
        assert!((b.mean_caliper_diameter() - 3.5).abs() < 1e-12);
        // The regular tetrahedron of edge a: b̄ = 6a (π − arccos(1/3))/4π = (3a/2π) arccos(−1/3) ≈ 0.9123 a.
        let t = Polyhedron::hull(&[
            [1.0, 1.0, 1.0],
            [1.0, -1.0, -1.0],
            [-1.0, 1.0, -1.0],
            [-1.0, -1.0, 1.0],
        ])
        .unwrap();
        let a = 8f64.sqrt();
        let want = 6.0 * a * (PI - (1.0f64 / 3.0).acos()) / (4.0 * PI);
        assert!((t.mean_caliper_diameter() - want).abs() < 1e-12);
    }

    #[test]
    fn random_sections_have_mean_area_volume_over_mean_caliper_diameter() {
        use rand::{RngExt, SeedableRng};
        // Isotropic uniform random planes hitting the body (a uniform direction, an offset uniform over
        // the bounding sphere, the misses dropped): E[A] = V/b̄ (unit cube: 2/3).
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let (_, body) = tilted_body();
        for (name, p) in [
            ("unit cube", unit_cube()),
            ("hull of 40 ellipsoid points", body),
        ] {
            let m = p.mass_properties();
            let centre = DVec3::from_array(m.centroid);
            let reach = p
                .vertices
                .iter()
                .map(|&q| DVec3::from_array(q).distance(centre))
                .fold(0.0, f64::max);
            let (mut sum, mut sum2, mut hits) = (0.0, 0.0, 0usize);
            while hits < 40_000 {
                let z: f64 = rng.random_range(-1.0..1.0);
                let a: f64 = rng.random_range(0.0..2.0 * PI);
                let s = (1.0 - z * z).sqrt();
                let n = DVec3::new(s * a.cos(), s * a.sin(), z);
                let h = n.dot(centre) + rng.random_range(-reach..reach);
                if let Some(sec) = plane_section(&p.vertices, &p.faces, n.to_array(), h) {
                    sum += sec.area;
                    sum2 += sec.area * sec.area;
                    hits += 1;
                }
            }
            let mean = sum / hits as f64;
            let se = ((sum2 / hits as f64 - mean * mean) / hits as f64).sqrt();
            let want = m.volume / p.mean_caliper_diameter();
            if name == "unit cube" {
                assert!((want - 2.0 / 3.0).abs() < 1e-12, "{want}");
            }
            println!(
                "{name}: mean section area {mean:.5} ± {se:.5} over {hits} random planes, V/b̄ = {want:.5}"
            );
            assert!(
                (mean - want).abs() < 4.0 * se,
                "mean {mean} ± {se}, V/b̄ = {want}"
            );
        }
    }
}
