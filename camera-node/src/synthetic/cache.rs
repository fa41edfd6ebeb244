//! The hand sprites, cached on disk: cutting the hands out of the photos (GrabCut) and warping
//! the pinch gestures takes seconds, and a restarted camera must be back in well under one. The
//! cache file is keyed by the photos' and the reference landmarks' bytes and by this format's
//! version, so a changed input or a changed sprite code (bump [`FORMAT`]) rebuilds it; a
//! missing, damaged or foreign file is rebuilt, never trusted.

use super::sprite::Sprite;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

/// Bump when the sprites' construction changes.
const FORMAT: u32 = 2;
const MAGIC: &[u8; 8] = b"RGBDSPR\x01";

/// A key from the inputs' bytes (FNV-1a, 64 bit).
pub fn key(inputs: &[&Path]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325 ^ u64::from(FORMAT);
    let mut eat = |bytes: &[u8]| {
        for b in bytes {
            h ^= u64::from(*b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    };
    eat(env!("CARGO_PKG_VERSION").as_bytes());
    for p in inputs {
        eat(p.to_string_lossy().as_bytes());
        eat(&std::fs::read(p).unwrap_or_default());
    }
    h
}

/// Where the sprites of `key` are cached.
pub fn path(key: u64) -> PathBuf {
    stage_runtime::paths::home()
        .join("cache")
        .join(format!("synthetic-sprites-{key:016x}.bin"))
}

#[derive(serde::Serialize, serde::Deserialize)]
struct Header {
    width: usize,
    height: usize,
    keypoints: Vec<[f64; 2]>,
    world: Vec<[f64; 3]>,
    palm_px: f64,
    palm_m: f64,
    wrist_half_width_px: f64,
    skin: [f64; 3],
}

/// Writes the sprite sets (to a temporary file, then renamed: a reader never sees half).
pub fn store(path: &Path, sets: &[&[Sprite]]) -> std::io::Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let tmp = path.with_extension(format!("tmp{}", std::process::id()));
    let mut f = std::io::BufWriter::new(std::fs::File::create(&tmp)?);
    f.write_all(MAGIC)?;
    f.write_all(&(sets.len() as u32).to_le_bytes())?;
    for set in sets {
        f.write_all(&(set.len() as u32).to_le_bytes())?;
        for s in *set {
            let header = serde_json::to_vec(&Header {
                width: s.width,
                height: s.height,
                keypoints: s.keypoints.to_vec(),
                world: s.world.to_vec(),
                palm_px: s.palm_px,
                palm_m: s.palm_m,
                wrist_half_width_px: s.wrist_half_width_px,
                skin: s.skin,
            })?;
            f.write_all(&(header.len() as u32).to_le_bytes())?;
            f.write_all(&header)?;
            f.write_all(&s.rgb)?;
            f.write_all(&s.mask)?;
            for d in &s.relative_depth {
                f.write_all(&d.to_le_bytes())?;
            }
        }
    }
    f.into_inner().map_err(|e| e.into_error())?.sync_all()?;
    std::fs::rename(&tmp, path)
}

fn u32_at(r: &mut impl Read) -> std::io::Result<u32> {
    let mut b = [0u8; 4];
    r.read_exact(&mut b)?;
    Ok(u32::from_le_bytes(b))
}

fn bad(what: &str) -> std::io::Error {
    std::io::Error::new(std::io::ErrorKind::InvalidData, what.to_owned())
}

/// Reads the sprite sets stored by [`store`].
pub fn load(path: &Path) -> std::io::Result<Vec<Vec<Sprite>>> {
    let mut f = std::io::BufReader::new(std::fs::File::open(path)?);
    let mut magic = [0u8; 8];
    f.read_exact(&mut magic)?;
    if &magic != MAGIC {
        return Err(bad("not a sprite cache"));
    }
    let sets = u32_at(&mut f)?;
    if sets > 16 {
        return Err(bad("too many sets"));
    }
    let mut out = Vec::new();
    for _ in 0..sets {
        let n = u32_at(&mut f)?;
        if n > 16 {
            return Err(bad("too many sprites"));
        }
        let mut set = Vec::new();
        for _ in 0..n {
            let len = u32_at(&mut f)? as usize;
            if len > 1 << 20 {
                return Err(bad("header too long"));
            }
            let mut header = vec![0u8; len];
            f.read_exact(&mut header)?;
            let h: Header = serde_json::from_slice(&header)?;
            let px = h
                .width
                .checked_mul(h.height)
                .filter(|p| *p > 0 && *p <= 4096 * 4096)
                .ok_or_else(|| bad("bad size"))?;
            let (Ok(keypoints), Ok(world)) = (h.keypoints.try_into(), h.world.try_into()) else {
                return Err(bad("not 21 landmarks"));
            };
            let mut rgb = vec![0u8; px * 3];
            f.read_exact(&mut rgb)?;
            let mut mask = vec![0u8; px];
            f.read_exact(&mut mask)?;
            let mut depth = vec![0u8; px * 4];
            f.read_exact(&mut depth)?;
            let relative_depth = depth
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect();
            set.push(Sprite {
                width: h.width,
                height: h.height,
                rgb,
                mask,
                keypoints,
                world,
                relative_depth,
                palm_px: h.palm_px,
                palm_m: h.palm_m,
                wrist_half_width_px: h.wrist_half_width_px,
                skin: h.skin,
            });
        }
        out.push(set);
    }
    Ok(out)
}
