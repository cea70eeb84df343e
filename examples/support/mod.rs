//! Shared pieces of the example programs: the denoiser's parameters as flags
//! ([`flags`]), and pictures: a small software renderer for point clouds (orthographic
//! projection, z-buffer, round splats, colour by a value) and raster helpers, written as
//! PNG with the `png` crate.
#![allow(dead_code)]

pub mod flags;
pub mod text;

use nalgebra::{Point3, Rotation3, Vector3};
use std::path::Path;

/// An RGB raster.
pub struct Image {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
}

impl Image {
    pub fn new(width: usize, height: usize, background: [u8; 3]) -> Self {
        Self { width, height, rgb: background.iter().copied().cycle().take(width * height * 3).collect() }
    }

    pub fn set(&mut self, x: usize, y: usize, c: [u8; 3]) {
        if x < self.width && y < self.height {
            let i = 3 * (y * self.width + x);
            self.rgb[i..i + 3].copy_from_slice(&c);
        }
    }

    /// Copies `other` with its top-left corner at `(x, y)`.
    pub fn blit(&mut self, other: &Image, x: usize, y: usize) {
        for j in 0..other.height {
            for i in 0..other.width {
                let k = 3 * (j * other.width + i);
                self.set(x + i, y + j, [other.rgb[k], other.rgb[k + 1], other.rgb[k + 2]]);
            }
        }
    }

    /// A line from `(x0, y0)` to `(x1, y1)` (pixel coordinates).
    pub fn line(&mut self, (x0, y0): (f64, f64), (x1, y1): (f64, f64), c: [u8; 3]) {
        let steps = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as usize).max(1);
        for s in 0..=steps {
            let t = s as f64 / steps as f64;
            let (x, y) = (x0 + t * (x1 - x0), y0 + t * (y1 - y0));
            if x >= 0.0 && y >= 0.0 {
                self.set(x.round() as usize, y.round() as usize, c);
            }
        }
    }

    pub fn save(&self, path: &Path) -> std::io::Result<()> {
        let file = std::fs::File::create(path)?;
        let mut encoder =
            png::Encoder::new(std::io::BufWriter::new(file), self.width as u32, self.height as u32);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header().map_err(std::io::Error::other)?;
        writer.write_image_data(&self.rgb).map_err(std::io::Error::other)
    }
}

/// A perceptual-ish colour map (dark blue → teal → yellow → red) for `t` in `[0, 1]`.
pub fn colour(t: f64) -> [u8; 3] {
    let stops = [
        (0.0, [40.0, 40.0, 140.0]),
        (0.35, [30.0, 150.0, 160.0]),
        (0.7, [240.0, 220.0, 60.0]),
        (1.0, [220.0, 40.0, 30.0]),
    ];
    let t = t.clamp(0.0, 1.0);
    for w in stops.windows(2) {
        let ((t0, c0), (t1, c1)) = (w[0], w[1]);
        if t <= t1 {
            let s = (t - t0) / (t1 - t0);
            return [0, 1, 2].map(|k| (c0[k] + s * (c1[k] - c0[k])) as u8);
        }
    }
    [220, 40, 30]
}

/// A diverging map (blue → white → red) for `t` in `[-1, 1]`.
pub fn diverging(t: f64) -> [u8; 3] {
    let t = t.clamp(-1.0, 1.0);
    if t < 0.0 {
        let s = 1.0 + t;
        [(40.0 + 215.0 * s) as u8, (70.0 + 185.0 * s) as u8, (180.0 + 75.0 * s) as u8]
    } else {
        let s = 1.0 - t;
        [(200.0 + 55.0 * s) as u8, (40.0 + 215.0 * s) as u8, (40.0 + 215.0 * s) as u8]
    }
}

/// An orthographic camera that frames a reference cloud.
pub struct View {
    rotation: Rotation3<f64>,
    centre: Point3<f64>,
    scale: f64,
    size: usize,
}

impl View {
    /// Looks at `reference` rotated by `yaw` about the vertical axis and `pitch` about the
    /// horizontal one, in a square image of `size` pixels.
    pub fn framing(reference: &[Point3<f64>], yaw: f64, pitch: f64, up: Vector3<f64>, size: usize) -> Self {
        let align = Rotation3::rotation_between(&up, &Vector3::y()).unwrap_or_else(Rotation3::identity);
        let rotation = Rotation3::from_euler_angles(pitch, 0.0, 0.0)
            * Rotation3::from_euler_angles(0.0, yaw, 0.0)
            * align;
        let projected: Vec<Vector3<f64>> = reference.iter().map(|p| rotation * p.coords).collect();
        let (mut lo, mut hi) = (Vector3::repeat(f64::INFINITY), Vector3::repeat(f64::NEG_INFINITY));
        for q in &projected {
            lo = lo.inf(q);
            hi = hi.sup(q);
        }
        let centre = Point3::from((lo + hi) / 2.0);
        let extent = (hi.x - lo.x).max(hi.y - lo.y).max(1e-12);
        Self { rotation, centre, scale: 0.9 * size as f64 / extent, size }
    }

    /// Renders `points` coloured by `colours`, nearer points on top, shaded by depth.
    pub fn render(&self, points: &[Point3<f64>], colours: &[[u8; 3]], splat: f64) -> Image {
        let mut image = Image::new(self.size, self.size, [250, 250, 250]);
        let mut depth = vec![f64::NEG_INFINITY; self.size * self.size];
        let projected: Vec<Vector3<f64>> =
            points.iter().map(|p| self.rotation * p.coords - self.centre.coords).collect();
        let (zmin, zmax) =
            projected.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), q| (a.min(q.z), b.max(q.z)));
        let half = self.size as f64 / 2.0;
        let r = splat.ceil() as i64;
        for (q, c) in projected.iter().zip(colours) {
            let (cx, cy) = (half + q.x * self.scale, half - q.y * self.scale);
            let shade = 0.55 + 0.45 * (q.z - zmin) / (zmax - zmin).max(1e-12);
            let c = c.map(|v| (v as f64 * shade) as u8);
            for dy in -r..=r {
                for dx in -r..=r {
                    if (dx * dx + dy * dy) as f64 > splat * splat {
                        continue;
                    }
                    let (x, y) = (cx as i64 + dx, cy as i64 + dy);
                    if x < 0 || y < 0 || x as usize >= self.size || y as usize >= self.size {
                        continue;
                    }
                    let k = y as usize * self.size + x as usize;
                    if q.z > depth[k] {
                        depth[k] = q.z;
                        image.set(x as usize, y as usize, c);
                    }
                }
            }
        }
        image
    }
}

/// A horizontal colour bar `width x height` of `map` over `[0, 1]`.
pub fn colour_bar(width: usize, height: usize, map: impl Fn(f64) -> [u8; 3]) -> Image {
    let mut image = Image::new(width, height, [0, 0, 0]);
    for x in 0..width {
        let c = map(x as f64 / (width - 1).max(1) as f64);
        for y in 0..height {
            image.set(x, y, c);
        }
    }
    image
}
