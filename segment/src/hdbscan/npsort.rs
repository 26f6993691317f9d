//! `np.argsort(keys)` with numpy's default `kind="quicksort"` on its portable code path
//! (no SIMD dispatch): an introsort whose permutation of equal keys we must reproduce,
//! because the Python `hdbscan` package orders equal-weight MST edges with it.
//!
//! The algorithm (numpy `npysort/quicksort.cpp`, `aquicksort_`): median-of-three pivot
//! moved next to the right end, Hoare partition that stops on keys equal to the pivot,
//! the smaller side sorted first with the larger pushed on a stack, insertion sort for
//! ranges of at most 16 keys, and a heapsort once the depth passes 2 floor(log2 n).
//! numpy's AVX2 / AVX-512 builds dispatch to x86-simd-sort instead, whose order of equal
//! keys differs by CPU; `NPY_DISABLE_CPU_FEATURES` selects this path there.

/// Ranges longer than this are partitioned (numpy: `pr - pl > SMALL_QUICKSORT`).
const SMALL: usize = 15;

/// The permutation `np.argsort(keys)` returns (portable numpy). Keys must not be NaN.
pub fn argsort(keys: &[f64]) -> Vec<u32> {
    argsort_by(keys.len(), |a, b| keys[a as usize] < keys[b as usize]).0
}

/// The same introsort over `n` items compared by `less`; also says whether a range fell
/// back to the heapsort (tests drive it there with an adversarial comparator).
pub fn argsort_by(n: usize, mut less: impl FnMut(u32, u32) -> bool) -> (Vec<u32>, bool) {
    let mut t: Vec<u32> = (0..n as u32).collect();
    let mut heap_used = false;
    if n < 2 {
        return (t, heap_used);
    }
    // (left, right, depth) of ranges still to sort, inclusive bounds.
    let mut stack: Vec<(usize, usize, i64)> = Vec::new();
    let (mut pl, mut pr) = (0usize, n - 1);
    let mut depth = 2 * (usize::BITS - 1 - n.leading_zeros()) as i64;
    loop {
        if depth < 0 {
            heap_used = true;
            heapsort(&mut t[pl..=pr], &mut less);
        } else {
            while pr - pl > SMALL {
                let pm = pl + ((pr - pl) >> 1);
                if less(t[pm], t[pl]) {
                    t.swap(pm, pl);
                }
                if less(t[pr], t[pm]) {
                    t.swap(pr, pm);
                }
                if less(t[pm], t[pl]) {
                    t.swap(pm, pl);
                }
                let pivot = t[pm];
                let mut pi = pl;
                let mut pj = pr - 1;
                t.swap(pm, pj);
                loop {
                    // Sentinels: t[pl] <= pivot and t[pr - 1] == pivot stop both scans.
                    pi += 1;
                    while less(t[pi], pivot) {
                        pi += 1;
                    }
                    pj -= 1;
                    while less(pivot, t[pj]) {
                        pj -= 1;
                    }
                    if pi >= pj {
                        break;
                    }
                    t.swap(pi, pj);
                }
                t.swap(pi, pr - 1);
                depth -= 1;
                if pi - pl < pr - pi {
                    stack.push((pi + 1, pr, depth));
                    pr = pi - 1;
                } else {
                    stack.push((pl, pi - 1, depth));
                    pl = pi + 1;
                }
            }
            for i in pl + 1..=pr {
                let vi = t[i];
                let mut j = i;
                while j > pl && less(vi, t[j - 1]) {
                    t[j] = t[j - 1];
                    j -= 1;
                }
                t[j] = vi;
            }
        }
        match stack.pop() {
            Some((l, r, d)) => {
                pl = l;
                pr = r;
                depth = d;
            }
            None => break,
        }
    }
    (t, heap_used)
}

/// numpy's `aheapsort_` (1-based sift-down heap) on one range of the permutation.
fn heapsort(t: &mut [u32], less: &mut impl FnMut(u32, u32) -> bool) {
    let n = t.len();
    if n < 2 {
        return;
    }
    // a[i] is t[i - 1].
    let mut sift = |t: &mut [u32], mut i: usize, n: usize, tmp: u32| {
        let mut j = 2 * i;
        while j <= n {
            if j < n && less(t[j - 1], t[j]) {
                j += 1;
            }
            if less(tmp, t[j - 1]) {
                t[i - 1] = t[j - 1];
                i = j;
                j += j;
            } else {
                break;
            }
        }
        t[i - 1] = tmp;
    };
    for l in (1..=n / 2).rev() {
        let tmp = t[l - 1];
        sift(t, l, n, tmp);
    }
    let mut m = n;
    while m > 1 {
        let tmp = t[m - 1];
        t[m - 1] = t[0];
        m -= 1;
        sift(t, 1, m, tmp);
    }
}

/// Keys on which this introsort (hence numpy's) exhausts its depth and heapsorts:
/// McIlroy's adversary ("A killer adversary for quicksort", 1999) run against it.
pub fn adversarial_keys(n: usize) -> Vec<f64> {
    let gas = n as u64;
    let mut val = vec![gas; n];
    let mut solid = 0u64;
    let mut candidate = 0u32;
    let _ = argsort_by(n, |x, y| {
        let (xi, yi) = (x as usize, y as usize);
        if val[xi] == gas && val[yi] == gas {
            let f = if x == candidate { xi } else { yi };
            val[f] = solid;
            solid += 1;
        }
        if val[xi] == gas {
            candidate = x;
        } else if val[yi] == gas {
            candidate = y;
        }
        val[xi] < val[yi]
    });
    val.into_iter().map(|v| v as f64).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg(seed: &mut u64) -> u64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        *seed >> 33
    }

    #[test]
    fn sorts_and_is_a_permutation() {
        let mut s = 7u64;
        for n in [0usize, 1, 2, 3, 16, 17, 18, 100, 1000, 5000] {
            for levels in [1u64, 3, 50, 1 << 30] {
                let keys: Vec<f64> = (0..n).map(|_| (lcg(&mut s) % levels) as f64).collect();
                let p = argsort(&keys);
                let mut seen = vec![false; n];
                for &i in &p {
                    assert!(!seen[i as usize]);
                    seen[i as usize] = true;
                }
                assert!(p
                    .windows(2)
                    .all(|w| keys[w[0] as usize] <= keys[w[1] as usize]));
            }
        }
    }

    #[test]
    fn short_ranges_are_insertion_sorted_so_stable() {
        // Up to 16 keys numpy only runs the insertion sort, which keeps equal keys in order.
        let keys = [
            3.0, 1.0, 3.0, 1.0, 2.0, 1.0, 3.0, 2.0, 1.0, 0.0, 3.0, 1.0, 2.0, 2.0, 1.0, 0.0,
        ];
        let p = argsort(&keys);
        let mut stable: Vec<u32> = (0..keys.len() as u32).collect();
        stable.sort_by(|a, b| keys[*a as usize].total_cmp(&keys[*b as usize]));
        assert_eq!(p, stable);
    }

    #[test]
    fn longer_ranges_reorder_ties_like_numpy() {
        // np.argsort of these keys with NPY_DISABLE_CPU_FEATURES="X86_V3 X86_V4" (numpy
        // 2.4.6); numpy's AVX2 path gives [1, 3, 7, 5, 13, ...] for the first.
        let keys: Vec<f64> = (0..17).map(|i| ((i + 1) % 2) as f64).collect();
        assert_eq!(
            argsort(&keys),
            [1, 3, 13, 5, 7, 15, 9, 11, 0, 14, 12, 8, 6, 4, 2, 10, 16]
        );
        let keys: Vec<f64> = (0..40).map(|i| ((i * 7) % 5) as f64).collect();
        assert_eq!(
            argsort(&keys),
            [
                0, 20, 15, 30, 10, 25, 35, 5, 23, 8, 33, 28, 13, 3, 38, 18, 6, 21, 1, 36, 16, 26,
                11, 31, 34, 29, 19, 14, 9, 4, 24, 39, 27, 22, 17, 12, 32, 7, 2, 37
            ]
        );
    }

    #[test]
    fn the_adversary_reaches_the_heapsort_which_sorts() {
        for n in [100usize, 2000] {
            let keys = adversarial_keys(n);
            let (p, heap) = argsort_by(n, |a, b| keys[a as usize] < keys[b as usize]);
            assert!(heap, "n {n}: no heapsort");
            assert!(p
                .windows(2)
                .all(|w| keys[w[0] as usize] <= keys[w[1] as usize]));
        }
        // Random keys never get there.
        let mut s = 1u64;
        let keys: Vec<f64> = (0..5000).map(|_| (lcg(&mut s) % 100) as f64).collect();
        assert!(!argsort_by(keys.len(), |a, b| keys[a as usize] < keys[b as usize]).1);
    }
}
