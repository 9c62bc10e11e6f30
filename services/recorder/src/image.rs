//! Field activations as pictures: 2-D max projections over two joint pairs (as in the paper's
//! Fig. 5), colour-mapped, side by side in one RGB image.

/// Pixels per unit of the field (a 16-unit axis becomes 128 pixels).
const SCALE: usize = 8;
/// Pixels between two panels.
const GAP: usize = 4;

/// The joint pairs drawn: (0, 1) and (2, 3) for a 4-D field, (0, 1) for 2-D or 3-D ones, the
/// axis against itself for a 1-D one.
pub fn pairs(ndim: usize) -> Vec<(usize, usize)> {
    match ndim {
        0 => Vec::new(),
        1 => vec![(0, 0)],
        2 | 3 => vec![(0, 1)],
        n => (0..n / 2).map(|k| (2 * k, 2 * k + 1)).collect(),
    }
}

/// Max projection of `act` (row-major over `shape`) onto dimensions `(a, b)`: for each cell
/// the maximum over the other dimensions, so every solution region shows.
pub fn project(shape: &[usize], act: &[f32], a: usize, b: usize) -> Vec<f32> {
    let (na, nb) = (shape[a], shape[b]);
    let mut strides = vec![1usize; shape.len()];
    for k in (0..shape.len().saturating_sub(1)).rev() {
        strides[k] = strides[k + 1] * shape[k + 1];
    }
    let mut grid = vec![0f32; na * nb];
    for (j, &v) in act.iter().enumerate() {
        if v > 0.0 {
            let ca = (j / strides[a]) % na;
            let cb = (j / strides[b]) % nb;
            let cell = &mut grid[ca * nb + cb];
            *cell = cell.max(v);
        }
    }
    grid
}

/// A colour map from dark blue (0) through green to yellow (1), close to viridis.
fn colour(t: f32) -> [u8; 3] {
    const STOPS: [[f32; 3]; 5] = [
        [68.0, 1.0, 84.0],
        [59.0, 82.0, 139.0],
        [33.0, 145.0, 140.0],
        [94.0, 201.0, 98.0],
        [253.0, 231.0, 37.0],
    ];
    let x = t.clamp(0.0, 1.0) * (STOPS.len() - 1) as f32;
    let k = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - k as f32;
    let mut out = [0u8; 3];
    for (c, o) in out.iter_mut().enumerate() {
        *o = (STOPS[k][c] + f * (STOPS[k + 1][c] - STOPS[k][c])).round() as u8;
    }
    out
}

/// [`colour`] in 256 steps, computed once.
fn palette() -> &'static [[u8; 3]; 256] {
    static LUT: std::sync::OnceLock<[[u8; 3]; 256]> = std::sync::OnceLock::new();
    LUT.get_or_init(|| std::array::from_fn(|k| colour(k as f32 / 255.0)))
}

/// An RGB picture (`rgb8`, row-major, `width * 3` bytes per row).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Picture {
    /// Pixels per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// The pixels.
    pub data: Vec<u8>,
}

/// The projections of `act` over [`pairs`], each scaled to its own maximum (a field at rest
/// is dark), side by side: rows are the pair's first joint, columns its second.
pub fn picture(shape: &[usize], act: &[f32]) -> Option<Picture> {
    let pairs = pairs(shape.len());
    if pairs.is_empty() || shape.iter().product::<usize>() != act.len() {
        return None;
    }
    let height = pairs.iter().map(|&(a, _)| shape[a]).max()? * SCALE;
    let widths: Vec<usize> = pairs.iter().map(|&(_, b)| shape[b] * SCALE).collect();
    let width = widths.iter().sum::<usize>() + GAP * (pairs.len() - 1);
    let mut data = vec![0u8; width * height * 3];
    let lut = palette();
    let mut x0 = 0;
    for (&(a, b), w) in pairs.iter().zip(&widths) {
        let grid = project(shape, act, a, b);
        let max = grid.iter().copied().fold(0f32, f32::max);
        let scale = if max > 0.0 { 255.0 / max } else { 0.0 };
        let nb = shape[b];
        // One row of pixels per cell row, then copied SCALE times.
        let mut line = vec![0u8; w * 3];
        for ca in 0..shape[a] {
            for (cb, px) in line.chunks_exact_mut(3 * SCALE).enumerate() {
                let c = lut[(grid[ca * nb + cb] * scale) as usize & 255];
                for p in px.chunks_exact_mut(3) {
                    p.copy_from_slice(&c);
                }
            }
            for row in ca * SCALE..(ca + 1) * SCALE {
                let at = (row * width + x0) * 3;
                data[at..at + w * 3].copy_from_slice(&line);
            }
        }
        x0 += w + GAP;
    }
    Some(Picture {
        width: width as u32,
        height: height as u32,
        data,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_projection_keeps_the_maximum_over_the_hidden_dimensions() {
        // 2 x 3 x 2, row-major: index = 6 i + 2 j + k.
        let shape = [2, 3, 2];
        let mut act = vec![0f32; 12];
        act[6 + 2 * 2 + 1] = 0.5; // (1, 2, 1)
        act[6 + 2 * 2] = 0.25; // (1, 2, 0)
        act[2] = 0.75; // (0, 1, 0)
        assert_eq!(
            project(&shape, &act, 0, 1),
            vec![0.0, 0.75, 0.0, 0.0, 0.0, 0.5]
        );
        assert_eq!(
            project(&shape, &act, 1, 2),
            vec![0.0, 0.0, 0.75, 0.0, 0.25, 0.5]
        );
    }

    #[test]
    fn a_picture_has_a_panel_per_pair_and_marks_the_peak() {
        let shape = [4, 4, 4, 4];
        let mut act = vec![0f32; 256];
        act[64 + 16 * 2 + 4 * 3] = 1.0; // (1, 2, 3, 0)
        let p = picture(&shape, &act).expect("a 4-D field");
        assert_eq!((p.width, p.height), (2 * 4 * 8 + 4, 4 * 8));
        assert_eq!(p.data.len(), (p.width * p.height * 3) as usize);
        let px = |x: u32, y: u32| {
            let i = ((y * p.width + x) * 3) as usize;
            [p.data[i], p.data[i + 1], p.data[i + 2]]
        };
        // Panel (0, 1): row 1, column 2 is the peak (yellow); elsewhere the colour of 0.
        assert_eq!(px(2 * 8 + 3, 8 + 3), colour(1.0));
        assert_eq!(px(0, 0), colour(0.0));
        assert_eq!(
            px(2 * 8 + 3, 0),
            colour(0.0),
            "the peak's column, another row"
        );
        // Panel (2, 3): row 3, column 0.
        assert_eq!(px(4 * 8 + 4 + 3, 3 * 8 + 3), colour(1.0));
        assert!(picture(&shape, &act[..255]).is_none());
    }
}
