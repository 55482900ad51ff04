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
        for a in 0..3 {
            for b in 0..3 {
                let want = if a == b { 32.0 / 6.0 } else { 0.0 };
                assert!((i[a][b] - want).abs() < 1e-9, "{a}{b}: {}", i[a][b]);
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
}
