//! Atlas packing of chart rectangles: shelves, tallest rectangles first, into a near-square
//! atlas; the caller scales the rectangles down while the atlas exceeds its maximum size.

/// Positions (top-left corners) of the rectangles and the atlas size.
pub(crate) struct Packing {
    pub positions: Vec<[u32; 2]>,
    pub width: u32,
    pub height: u32,
}

/// Shelf packing of `sizes` (width, height), each at least 1 x 1.
pub(crate) fn pack(sizes: &[(u32, u32)]) -> Packing {
    let area: f64 = sizes.iter().map(|&(w, h)| w as f64 * h as f64).sum();
    let widest = sizes.iter().map(|s| s.0).max().unwrap_or(1);
    // Shelves waste some space at their ends and above shorter rectangles; aim a little wide.
    let width = widest.max((area * 1.15).sqrt().ceil() as u32).max(1);
    let mut order: Vec<usize> = (0..sizes.len()).collect();
    order.sort_by(|&a, &b| {
        sizes[b]
            .1
            .cmp(&sizes[a].1)
            .then(sizes[b].0.cmp(&sizes[a].0))
            .then(a.cmp(&b))
    });
    let mut positions = vec![[0u32; 2]; sizes.len()];
    let (mut x, mut y, mut shelf_height) = (0u32, 0u32, 0u32);
    let mut used_width = 0u32;
    for i in order {
        let (w, h) = sizes[i];
        if x + w > width {
            y += shelf_height;
            x = 0;
            shelf_height = 0;
        }
        positions[i] = [x, y];
        x += w;
        used_width = used_width.max(x);
        shelf_height = shelf_height.max(h);
    }
    Packing {
        positions,
        width: used_width.max(1),
        height: (y + shelf_height).max(1),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn packed_rectangles_do_not_overlap_and_fit() {
        let sizes: Vec<(u32, u32)> = (0..200u32)
            .map(|i| (1 + (i * 37) % 50, 1 + (i * 91) % 40))
            .collect();
        let p = pack(&sizes);
        let mut occupied = vec![false; (p.width * p.height) as usize];
        for (s, pos) in sizes.iter().zip(&p.positions) {
            assert!(pos[0] + s.0 <= p.width && pos[1] + s.1 <= p.height);
            for y in pos[1]..pos[1] + s.1 {
                for x in pos[0]..pos[0] + s.0 {
                    let k = (y * p.width + x) as usize;
                    assert!(!occupied[k], "overlap at {x},{y}");
                    occupied[k] = true;
                }
            }
        }
        let area: u32 = sizes.iter().map(|s| s.0 * s.1).sum();
        // Shelf packing of mixed sizes should fill at least 60 % of the atlas.
        assert!(area as f64 / (p.width * p.height) as f64 > 0.6);
    }
}
