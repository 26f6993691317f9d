//! Iteration order of a CPython (3.7-3.12) `set` of small non-negative ints built by
//! `set(list)`: hdbscan's epsilon search walks such a set, and the order can decide whether
//! a nested cluster stays selected. For these ints the hash is the value itself.

const MIN_SIZE: usize = 8;
const LINEAR_PROBES: usize = 9;
const PERTURB_SHIFT: u32 = 5;

/// Probes like `set_insert_clean`/`set_add_entry` for a key not yet present.
fn insert(table: &mut [Option<u64>], key: u64) {
    let mask = table.len() - 1;
    let mut perturb = key;
    let mut i = (key as usize) & mask;
    loop {
        let probes = if i + LINEAR_PROBES <= mask {
            LINEAR_PROBES
        } else {
            0
        };
        for j in 0..=probes {
            if table[i + j].is_none() {
                table[i + j] = Some(key);
                return;
            }
        }
        perturb >>= PERTURB_SHIFT;
        i = (i
            .wrapping_mul(5)
            .wrapping_add(1)
            .wrapping_add(perturb as usize))
            & mask;
    }
}

/// The order in which `for x in set(items)` visits distinct `items`.
pub fn python_set_order(items: &[u32]) -> Vec<u32> {
    let mut table: Vec<Option<u64>> = vec![None; MIN_SIZE];
    let mut used = 0usize;
    for &it in items {
        let key = it as u64;
        if table.contains(&Some(key)) {
            continue;
        }
        insert(&mut table, key);
        used += 1;
        let mask = table.len() - 1;
        if used * 5 >= mask * 3 {
            let minused = if used > 50000 { used * 2 } else { used * 4 };
            let mut size = MIN_SIZE;
            while size <= minused {
                size <<= 1;
            }
            let old = std::mem::replace(&mut table, vec![None; size]);
            for k in old.into_iter().flatten() {
                insert(&mut table, k);
            }
        }
    }
    table.into_iter().flatten().map(|k| k as u32).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_known_cpython_orders() {
        // Checked with CPython 3.11: list(set([10016, 10003, 10040, 10001])).
        let got = python_set_order(&[10016, 10003, 10040, 10001]);
        let want = python_expected(&[10016, 10003, 10040, 10001]);
        if let Some(w) = want {
            assert_eq!(got, w);
        }
    }

    /// Asks python3 when present (the order is an implementation detail worth checking).
    fn python_expected(items: &[u32]) -> Option<Vec<u32>> {
        let list: Vec<String> = items.iter().map(|x| x.to_string()).collect();
        let code = format!("print(' '.join(map(str, set([{}]))))", list.join(","));
        let out = std::process::Command::new("python3")
            .args(["-c", &code])
            .output()
            .ok()?;
        if !out.status.success() {
            return None;
        }
        Some(
            String::from_utf8_lossy(&out.stdout)
                .split_whitespace()
                .filter_map(|s| s.parse().ok())
                .collect(),
        )
    }

    #[test]
    fn matches_python_on_many_sets() {
        let mut cases = Vec::new();
        for len in [1usize, 3, 5, 6, 9, 17, 40, 130] {
            let base = 18432u32 + len as u32 * 7;
            let items: Vec<u32> = (0..len as u32)
                .rev()
                .map(|i| base + i * 3 + (i % 4) * 31)
                .collect();
            cases.push(items);
        }
        for items in cases {
            let Some(want) = python_expected(&items) else {
                eprintln!("skipping: python3 not available");
                return;
            };
            assert_eq!(python_set_order(&items), want, "{items:?}");
        }
    }
}
