//! What a run looked like, so a newcomer sees what happened without opening a tool: the
//! operator camera and the tripod camera side by side, either as a contact sheet (a pair every
//! few seconds, in a grid, one PNG) or as an H.264 video of the pairs (MP4, 10 frames a second).

use lerobot_export::video::VideoWriter;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use transport::{services, FrameSubscriber, TeleopNode};

/// Seconds between two tiles of a contact sheet.
const EVERY: Duration = Duration::from_secs(3);
/// Frames per second of the video.
const VIDEO_FPS: u32 = 10;
/// Tile half width and height, pixels (each view is scaled into it).
const TILE: (usize, usize) = (320, 240);
/// Tiles per row.
const COLUMNS: usize = 2;
/// How long the sheet waits for the first tripod frame before it shows the operator alone
/// (a run without rendering, or a tripod camera that never comes).
const TRIPOD_GRACE: Duration = Duration::from_secs(10);

/// Where the pairs go.
enum Output {
    /// The tiles of a contact sheet, written at the end.
    Sheet(Vec<Vec<u8>>),
    /// A video being encoded.
    Video(VideoWriter),
}

/// The pairs taken so far.
pub struct ContactSheet {
    operator: FrameSubscriber,
    tripod: FrameSubscriber,
    last: Option<Instant>,
    /// When the first operator frame came.
    first_operator: Option<Instant>,
    every: Duration,
    out: Output,
    path: PathBuf,
    pairs: usize,
}

/// `rgb` (`w` x `h`) scaled (nearest pixel) into a `TILE` box at column offset `x0` of `out`.
fn blit(rgb: &[u8], w: usize, h: usize, out: &mut [u8], out_w: usize, x0: usize) {
    for y in 0..TILE.1 {
        let sy = y * h / TILE.1;
        for x in 0..TILE.0 {
            let sx = x * w / TILE.0;
            let s = (sy * w + sx) * 3;
            let d = (y * out_w + x0 + x) * 3;
            out[d..d + 3].copy_from_slice(&rgb[s..s + 3]);
        }
    }
}

impl ContactSheet {
    /// Subscribes to the operator and tripod cameras, for a contact sheet (`path` ending in
    /// .png) or a video (.mp4).
    pub fn new(node: &TeleopNode, path: &Path) -> anyhow::Result<Self> {
        let (every, out) = match path.extension().and_then(|e| e.to_str()) {
            Some("png") => (EVERY, Output::Sheet(Vec::new())),
            Some("mp4") => (
                Duration::from_secs_f64(1.0 / f64::from(VIDEO_FPS)),
                Output::Video(VideoWriter::create(
                    path,
                    2 * TILE.0 as u32,
                    TILE.1 as u32,
                    VIDEO_FPS,
                )?),
            ),
            _ => anyhow::bail!(
                "--video {}: give a .mp4 (a video) or a .png (a contact sheet)",
                path.display()
            ),
        };
        Ok(Self {
            operator: FrameSubscriber::on(node, services::FRAMES, 1)?,
            tripod: FrameSubscriber::on(node, services::ROBOT_TRIPOD_FRAMES, 1)?,
            last: None,
            first_operator: None,
            every,
            out,
            path: path.to_owned(),
            pairs: 0,
        })
    }

    /// Takes a pair when one is due.
    pub fn poll(&mut self) -> anyhow::Result<()> {
        if self.last.is_some_and(|t| t.elapsed() < self.every) {
            return Ok(());
        }
        let (Ok(Some(op)), tripod) = (self.operator.latest(), self.tripod.latest()) else {
            return Ok(());
        };
        let Ok(op) = op.view() else { return Ok(()) };
        let first = *self.first_operator.get_or_insert_with(Instant::now);
        let tripod = match tripod {
            Ok(Some(t)) => Some(t),
            // The simulation's renderer starts a moment after the camera: no black half tile.
            _ if self.pairs == 0 && first.elapsed() < TRIPOD_GRACE => return Ok(()),
            _ => None,
        };
        self.last = Some(Instant::now());
        let out_w = TILE.0 * 2;
        let mut tile = vec![30u8; out_w * TILE.1 * 3];
        blit(
            op.color,
            op.header.width as usize,
            op.header.height as usize,
            &mut tile,
            out_w,
            0,
        );
        if let Some(t) = tripod {
            if let Ok(v) = t.view() {
                blit(
                    v.color,
                    v.header.width as usize,
                    v.header.height as usize,
                    &mut tile,
                    out_w,
                    TILE.0,
                );
            }
        }
        match &mut self.out {
            Output::Sheet(tiles) => tiles.push(tile),
            Output::Video(v) => v.push(&tile)?,
        }
        self.pairs += 1;
        Ok(())
    }

    /// Finishes the video or writes the sheet; returns where.
    pub fn finish(self) -> anyhow::Result<PathBuf> {
        anyhow::ensure!(self.pairs > 0, "no frames came for {}", self.path.display());
        match self.out {
            Output::Sheet(tiles) => write_sheet(&tiles, &self.path)?,
            Output::Video(v) => {
                v.finish()?;
            }
        }
        Ok(self.path)
    }
}

/// Writes tiles as one PNG, `COLUMNS` a row.
fn write_sheet(tiles: &[Vec<u8>], path: &Path) -> anyhow::Result<()> {
    let tile_w = TILE.0 * 2;
    let rows = tiles.len().div_ceil(COLUMNS);
    let (w, h) = (tile_w * COLUMNS, TILE.1 * rows);
    let mut img = vec![20u8; w * h * 3];
    for (i, tile) in tiles.iter().enumerate() {
        let (cx, cy) = (i % COLUMNS, i / COLUMNS);
        for y in 0..TILE.1 {
            let d = ((cy * TILE.1 + y) * w + cx * tile_w) * 3;
            img[d..d + tile_w * 3].copy_from_slice(&tile[y * tile_w * 3..(y + 1) * tile_w * 3]);
        }
    }
    let file = std::io::BufWriter::new(std::fs::File::create(path)?);
    let mut enc = png::Encoder::new(file, w as u32, h as u32);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.write_header()?.write_image_data(&img)?;
    Ok(())
}
