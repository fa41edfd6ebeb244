//! Coarse copies of the arm's meshes for the rendered cameras. gym-xarm's meshes hold about
//! 120 000 triangles; Mesa's software rasteriser spends ~40 ms a frame on them whatever the
//! image size, which is a core's worth at two cameras and 12 Hz. Vertex clustering (every vertex
//! in a grid cell moves to the cell's mean; triangles that collapse go) keeps each link's shape
//! to within a cell, a few millimetres: less than a pixel of a 320x240 view. The physics keeps
//! the full meshes.

use std::collections::HashMap;

/// A mesh as MuJoCo's MJCF takes it inline: vertices and triangles indexing them.
#[derive(Debug, Clone, PartialEq)]
pub struct IndexedMesh {
    /// Vertex positions.
    pub vertices: Vec<[f32; 3]>,
    /// Triangles, counter-clockwise seen from outside (as the source).
    pub faces: Vec<[u32; 3]>,
}

/// Why a mesh file could not be read.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum StlError {
    /// Neither STL nor OBJ.
    #[error("meshes are read from .stl and .obj files, not {0:?}")]
    Unsupported(String),
    /// An OBJ line that is not what the format says.
    #[error("line {line} of the OBJ file is malformed: {text:?}")]
    Obj {
        /// Its number, from 1.
        line: usize,
        /// The line.
        text: String,
    },
    /// Shorter than its header says.
    #[error("not a binary STL: {len} bytes, but its header announces {triangles} triangles")]
    Truncated {
        /// The file's length.
        len: usize,
        /// The triangles the header announces.
        triangles: u32,
    },
}

/// The triangles of a mesh file, by its extension: binary or ASCII STL, or Wavefront OBJ
/// (vertices and faces; polygons as fans).
pub fn parse_mesh(path: &std::path::Path, bytes: &[u8]) -> Result<Vec<[[f32; 3]; 3]>, StlError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or_default()
        .to_ascii_lowercase();
    match ext.as_str() {
        "stl" if bytes.starts_with(b"solid") && parse_binary_stl(bytes).is_err() => {
            Ok(parse_ascii_stl(bytes))
        }
        "stl" => parse_binary_stl(bytes),
        "obj" => parse_obj(bytes),
        _ => Err(StlError::Unsupported(ext)),
    }
}

/// The triangles of an ASCII STL file (its `vertex` lines, three a facet).
fn parse_ascii_stl(bytes: &[u8]) -> Vec<[[f32; 3]; 3]> {
    let text = String::from_utf8_lossy(bytes);
    let corners: Vec<[f32; 3]> = text
        .lines()
        .filter_map(|l| l.trim().strip_prefix("vertex "))
        .filter_map(|v| {
            let c: Vec<f32> = v.split_whitespace().filter_map(|x| x.parse().ok()).collect();
            (c.len() == 3).then(|| [c[0], c[1], c[2]])
        })
        .collect();
    corners.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect()
}

/// The triangles of a Wavefront OBJ file: `v x y z` and `f a b c ...` (1-based or negative
/// indices, `a/t/n` forms); everything else (normals, texture coordinates, groups) ignored.
fn parse_obj(bytes: &[u8]) -> Result<Vec<[[f32; 3]; 3]>, StlError> {
    let text = String::from_utf8_lossy(bytes);
    let mut vertices: Vec<[f32; 3]> = Vec::new();
    let mut triangles = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let bad = || StlError::Obj {
            line: n + 1,
            text: line.chars().take(80).collect(),
        };
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => {
                let c: Vec<f32> = words
                    .take(3)
                    .map(|x| x.parse().map_err(|_| bad()))
                    .collect::<Result<_, _>>()?;
                let [x, y, z] = c[..] else { return Err(bad()) };
                vertices.push([x, y, z]);
            }
            Some("f") => {
                let corner = |w: &str| -> Result<[f32; 3], StlError> {
                    let i: i64 = w
                        .split('/')
                        .next()
                        .unwrap_or_default()
                        .parse()
                        .map_err(|_| bad())?;
                    let index = if i < 0 { vertices.len() as i64 + i } else { i - 1 };
                    usize::try_from(index)
                        .ok()
                        .and_then(|i| vertices.get(i).copied())
                        .ok_or_else(bad)
                };
                let poly: Vec<[f32; 3]> = words.map(corner).collect::<Result<_, _>>()?;
                if poly.len() < 3 {
                    return Err(bad());
                }
                for k in 1..poly.len() - 1 {
                    triangles.push([poly[0], poly[k], poly[k + 1]]);
                }
            }
            _ => {}
        }
    }
    Ok(triangles)
}

/// The triangles of a binary STL file.
pub fn parse_binary_stl(bytes: &[u8]) -> Result<Vec<[[f32; 3]; 3]>, StlError> {
    let count = bytes
        .get(80..84)
        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .ok_or(StlError::Truncated {
            len: bytes.len(),
            triangles: 0,
        })?;
    let body = &bytes[84..];
    if (body.len() as u64) < u64::from(count) * 50 {
        return Err(StlError::Truncated {
            len: bytes.len(),
            triangles: count,
        });
    }
    let f = |b: &[u8], i: usize| f32::from_le_bytes([b[4 * i], b[4 * i + 1], b[4 * i + 2], b[4 * i + 3]]);
    Ok(body
        .chunks_exact(50)
        .take(count as usize)
        .map(|t| {
            // 12 bytes of normal, then three corners
            let c = &t[12..48];
            [
                [f(c, 0), f(c, 1), f(c, 2)],
                [f(c, 3), f(c, 4), f(c, 5)],
                [f(c, 6), f(c, 7), f(c, 8)],
            ]
        })
        .collect())
}

/// Clusters the vertices of `triangles` on a grid of `cell` metres.
pub fn cluster(triangles: &[[[f32; 3]; 3]], cell: f32) -> IndexedMesh {
    let key = |p: &[f32; 3]| p.map(|v| (v / cell).floor() as i32);
    // cell -> (sum of its corners, their count, its vertex index)
    let mut cells: HashMap<[i32; 3], ([f64; 3], u32, u32)> = HashMap::new();
    let mut faces = Vec::new();
    let mut seen = std::collections::HashSet::new();
    for t in triangles {
        if t.iter().flatten().any(|v| !v.is_finite()) {
            continue;
        }
        let k = t.each_ref().map(key);
        if k[0] == k[1] || k[1] == k[2] || k[0] == k[2] {
            continue;
        }
        let mut sorted = k;
        sorted.sort_unstable();
        if !seen.insert(sorted) {
            continue;
        }
        let mut ids = [0u32; 3];
        for (i, (corner, k)) in t.iter().zip(k).enumerate() {
            let next = cells.len() as u32;
            let e = cells.entry(k).or_insert(([0.0; 3], 0, next));
            for (s, v) in e.0.iter_mut().zip(corner) {
                *s += f64::from(*v);
            }
            e.1 += 1;
            ids[i] = e.2;
        }
        faces.push(ids);
    }
    // a cell is numbered when a kept triangle first uses it: the numbers are dense
    let mut order: Vec<_> = cells.into_values().collect();
    order.sort_unstable_by_key(|c| c.2);
    let vertices = order
        .iter()
        .map(|(s, n, _)| s.map(|v| (v / f64::from(*n)) as f32))
        .collect();
    IndexedMesh { vertices, faces }
}

/// Clusters with the finest cell (from `min_cell` metres up, 25 % at a time) that leaves at
/// most `max_faces` triangles.
pub fn decimate(triangles: &[[[f32; 3]; 3]], max_faces: usize, min_cell: f32) -> IndexedMesh {
    let mut cell = min_cell;
    loop {
        let mesh = cluster(triangles, cell);
        if mesh.faces.len() <= max_faces || cell > min_cell * 1000.0 {
            return mesh;
        }
        cell *= 1.25;
    }
}

impl IndexedMesh {
    /// The mesh as MJCF: `<mesh name=".." vertex=".." face=".."/>`.
    pub fn to_mjcf(&self, name: &str) -> String {
        use std::fmt::Write;
        let mut out = format!("<mesh name=\"{name}\" vertex=\"");
        for v in &self.vertices {
            let _ = write!(out, "{} {} {} ", v[0], v[1], v[2]);
        }
        out.push_str("\" face=\"");
        for f in &self.faces {
            let _ = write!(out, "{} {} {} ", f[0], f[1], f[2]);
        }
        out.push_str("\"/>");
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A sphere of radius `r` as a fine triangle soup (the STL way: corners repeated).
    fn sphere(r: f32, n: usize) -> Vec<[[f32; 3]; 3]> {
        let p = |i: usize, j: usize| {
            let th = std::f32::consts::PI * i as f32 / n as f32;
            let ph = 2.0 * std::f32::consts::PI * j as f32 / n as f32;
            [r * th.sin() * ph.cos(), r * th.sin() * ph.sin(), r * th.cos()]
        };
        let mut t = Vec::new();
        for i in 0..n {
            for j in 0..n {
                t.push([p(i, j), p(i + 1, j), p(i + 1, j + 1)]);
                t.push([p(i, j), p(i + 1, j + 1), p(i, j + 1)]);
            }
        }
        t
    }

    fn stl(triangles: &[[[f32; 3]; 3]]) -> Vec<u8> {
        let mut b = vec![0u8; 80];
        b.extend((triangles.len() as u32).to_le_bytes());
        for t in triangles {
            b.extend([0u8; 12]);
            for v in t.iter().flatten() {
                b.extend(v.to_le_bytes());
            }
            b.extend([0u8; 2]);
        }
        b
    }

    #[test]
    fn a_binary_stl_reads_back_its_triangles_and_a_short_one_is_refused() {
        let s = sphere(0.05, 8);
        let bytes = stl(&s);
        assert_eq!(parse_binary_stl(&bytes).unwrap(), s);
        assert!(matches!(
            parse_binary_stl(&bytes[..bytes.len() - 10]),
            Err(StlError::Truncated { .. })
        ));
        assert!(parse_binary_stl(&[0; 20]).is_err());
    }

    #[test]
    fn clustering_keeps_the_shape_within_a_cell_with_far_fewer_triangles() {
        let soup = sphere(0.05, 120); // 28 800 triangles
        let cell = 0.006;
        let m = decimate(&soup, 2000, cell);
        assert!(m.faces.len() <= 2000 && m.faces.len() > 200, "{}", m.faces.len());
        // every vertex stays near the surface (within a cell of it)
        for v in &m.vertices {
            let r = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            assert!((r - 0.05).abs() < 0.02, "{r}");
        }
        // every vertex is used, every index is valid, no triangle collapsed
        let mut used = vec![false; m.vertices.len()];
        for f in &m.faces {
            assert!(f[0] != f[1] && f[1] != f[2] && f[0] != f[2]);
            for i in f {
                used[*i as usize] = true;
            }
        }
        assert!(used.iter().all(|u| *u));
        // the triangles still face outwards
        let outward = m
            .faces
            .iter()
            .filter(|f| {
                let [a, b, c] = f.map(|i| nalgebra::Vector3::from(m.vertices[i as usize]));
                (b - a).cross(&(c - a)).dot(&(a + b + c)) > 0.0
            })
            .count();
        assert!(
            outward as f64 > 0.95 * m.faces.len() as f64,
            "{outward} of {}",
            m.faces.len()
        );
    }

    #[test]
    fn inline_mjcf_lists_every_vertex_and_face() {
        let m = cluster(&sphere(0.05, 10), 0.01);
        let x = m.to_mjcf("ball");
        assert!(x.starts_with("<mesh name=\"ball\" vertex=\""));
        let vertex = x.split("vertex=\"").nth(1).unwrap().split('"').next().unwrap();
        let face = x.split("face=\"").nth(1).unwrap().split('"').next().unwrap();
        assert_eq!(vertex.split_whitespace().count(), 3 * m.vertices.len());
        assert_eq!(face.split_whitespace().count(), 3 * m.faces.len());
    }
}
