//! A contact sheet of a run: every few seconds the operator camera and the tripod camera side
//! by side, in a grid, as one PNG, so a newcomer sees what happened without opening a tool.

use shared_types::transport::{services, FrameSubscriber, TeleopNode, TransportError};
use std::path::Path;
use std::time::{Duration, Instant};

/// Seconds between two tiles.
const EVERY: Duration = Duration::from_secs(3);
/// Tile half width and height, pixels (each view is scaled into it).
const TILE: (usize, usize) = (320, 240);
/// Tiles per row.
const COLUMNS: usize = 2;
/// How long the sheet waits for the first tripod frame before it shows the operator alone
/// (a run without rendering, or a tripod camera that never comes).
const TRIPOD_GRACE: Duration = Duration::from_secs(10);

/// The tiles collected so far.
pub struct ContactSheet {
    operator: FrameSubscriber,
    tripod: FrameSubscriber,
    last: Option<Instant>,
    /// When the first operator frame came.
    first_operator: Option<Instant>,
    tiles: Vec<Vec<u8>>,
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
    /// Subscribes to the operator and tripod cameras.
    pub fn new(node: &TeleopNode) -> Result<Self, TransportError> {
        Ok(Self {
            operator: FrameSubscriber::on(node, services::FRAMES, 1)?,
            tripod: FrameSubscriber::on(node, services::ROBOT_TRIPOD_FRAMES, 1)?,
            last: None,
            first_operator: None,
            tiles: Vec::new(),
        })
    }

    /// Takes a tile when one is due.
    pub fn poll(&mut self) {
        if self.last.is_some_and(|t| t.elapsed() < EVERY) {
            return;
        }
        let (Ok(Some(op)), tripod) = (self.operator.latest(), self.tripod.latest()) else {
            return;
        };
        let Ok(op) = op.view() else { return };
        let first = *self.first_operator.get_or_insert_with(Instant::now);
        let tripod = match tripod {
            Ok(Some(t)) => Some(t),
            // The simulation's renderer starts a moment after the camera: no black half tile.
            _ if self.tiles.is_empty() && first.elapsed() < TRIPOD_GRACE => return,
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
        self.tiles.push(tile);
    }

    /// Writes the tiles as one PNG.
    pub fn write(&self, path: &Path) -> anyhow::Result<()> {
        anyhow::ensure!(!self.tiles.is_empty(), "no frames came for the contact sheet");
        let tile_w = TILE.0 * 2;
        let rows = self.tiles.len().div_ceil(COLUMNS);
        let (w, h) = (tile_w * COLUMNS, TILE.1 * rows);
        let mut img = vec![20u8; w * h * 3];
        for (i, tile) in self.tiles.iter().enumerate() {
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
}
