//! From the MST to flat labels, following `hdbscan` 0.8.x (`_hdbscan_linkage.label`,
//! `_hdbscan_tree.condense_tree`, `compute_stability`, `get_clusters`, `do_labelling`),
//! including its row orders, its float32 subtree sums in EOM and the iteration order of the
//! Python set in the epsilon search, because those decide near-ties.

use super::mst::MstEdge;
use super::pyset::python_set_order;

/// Single-linkage merge: clusters `left` and `right` (ids < n are points) at `distance`.
#[derive(Debug, Clone, Copy)]
pub struct Merge {
    /// One merged cluster.
    pub left: u32,
    /// The other merged cluster.
    pub right: u32,
    /// Merge distance.
    pub distance: f64,
    /// Points in the merged cluster.
    pub size: u32,
}

/// scipy-style linkage from MST edges already sorted by weight; new nodes are n, n+1, ...
pub fn single_linkage(n: usize, sorted: &[MstEdge]) -> Vec<Merge> {
    // Union-find whose roots carry the current cluster node id.
    let total = 2 * n;
    let mut parent: Vec<u32> = (0..total as u32).collect();
    let mut size = vec![1u32; total];
    fn find(parent: &mut [u32], mut x: u32) -> u32 {
        let mut root = x;
        while parent[root as usize] != root {
            root = parent[root as usize];
        }
        while parent[x as usize] != root {
            let p = parent[x as usize];
            parent[x as usize] = root;
            x = p;
        }
        root
    }
    let mut out = Vec::with_capacity(sorted.len());
    for (next, e) in (n as u32..).zip(sorted) {
        let aa = find(&mut parent, e.a);
        let bb = find(&mut parent, e.b);
        let s = size[aa as usize] + size[bb as usize];
        out.push(Merge {
            left: aa,
            right: bb,
            distance: e.weight,
            size: s,
        });
        parent[aa as usize] = next;
        parent[bb as usize] = next;
        size[next as usize] = s;
    }
    out
}

/// A condensed-tree row: `child` (point < n, or cluster >= n) leaves `parent` at `lambda`.
#[derive(Debug, Clone, Copy)]
pub struct Row {
    /// Parent cluster id (>= n).
    pub parent: u32,
    /// Child point (< n) or cluster (>= n).
    pub child: u32,
    /// `1 / distance` at which the child leaves.
    pub lambda: f64,
    /// Points in the child.
    pub size: u32,
}

/// Breadth-first node list of the hierarchy from `root`, as `bfs_from_hierarchy`.
fn bfs(hier: &[Merge], n: usize, root: u32, out: &mut Vec<u32>) {
    out.clear();
    out.push(root);
    let mut start = 0;
    while start < out.len() {
        let end = out.len();
        for i in start..end {
            let x = out[i];
            if x as usize >= n {
                let m = hier[x as usize - n];
                out.push(m.left);
                out.push(m.right);
            }
        }
        start = end;
    }
}

/// `condense_tree(hierarchy, min_cluster_size)`; the root cluster is n.
pub fn condense(hier: &[Merge], n: usize, min_cluster_size: usize) -> Vec<Row> {
    let mut rows = Vec::with_capacity(2 * n);
    if hier.is_empty() {
        return rows;
    }
    let root = 2 * hier.len() as u32; // = 2n - 2
    let mut node_list = Vec::new();
    bfs(hier, n, root, &mut node_list);
    let mut relabel = vec![0u32; root as usize + 1];
    relabel[root as usize] = n as u32;
    let mut ignore = vec![false; root as usize + 1];
    let mut next_label = n as u32 + 1;
    let mut sub = Vec::new();
    let count = |x: u32| -> usize {
        if (x as usize) >= n {
            hier[x as usize - n].size as usize
        } else {
            1
        }
    };
    for &node in &node_list {
        if (node as usize) < n || ignore[node as usize] {
            continue;
        }
        let m = hier[node as usize - n];
        let lambda = if m.distance > 0.0 {
            1.0 / m.distance
        } else {
            f64::INFINITY
        };
        let (lc, rc) = (count(m.left), count(m.right));
        let p = relabel[node as usize];
        let mut fall_out = |side: u32, rows: &mut Vec<Row>, ignore: &mut Vec<bool>| {
            bfs(hier, n, side, &mut sub);
            for &s in &sub {
                if (s as usize) < n {
                    rows.push(Row {
                        parent: p,
                        child: s,
                        lambda,
                        size: 1,
                    });
                }
                ignore[s as usize] = true;
            }
        };
        if lc >= min_cluster_size && rc >= min_cluster_size {
            relabel[m.left as usize] = next_label;
            rows.push(Row {
                parent: p,
                child: next_label,
                lambda,
                size: lc as u32,
            });
            next_label += 1;
            relabel[m.right as usize] = next_label;
            rows.push(Row {
                parent: p,
                child: next_label,
                lambda,
                size: rc as u32,
            });
            next_label += 1;
        } else if lc < min_cluster_size && rc < min_cluster_size {
            fall_out(m.left, &mut rows, &mut ignore);
            fall_out(m.right, &mut rows, &mut ignore);
        } else if lc < min_cluster_size {
            relabel[m.right as usize] = p;
            fall_out(m.left, &mut rows, &mut ignore);
        } else {
            relabel[m.left as usize] = p;
            fall_out(m.right, &mut rows, &mut ignore);
        }
    }
    rows
}

/// Cluster selection method.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Selection {
    /// Excess of mass (the package's default).
    Eom,
    /// Leaves of the condensed tree.
    Leaf,
}

/// Stability per cluster id (index = id - n), summed in row order as `compute_stability`.
pub fn stability(rows: &[Row], n: usize, n_clusters: usize) -> (Vec<f64>, Vec<f64>) {
    let mut birth = vec![f64::NAN; n_clusters];
    for r in rows {
        if r.child as usize >= n {
            birth[r.child as usize - n] = r.lambda;
        }
    }
    birth[0] = 0.0;
    let mut stab = vec![0.0f64; n_clusters];
    for r in rows {
        let pi = r.parent as usize - n;
        stab[pi] += (r.lambda - birth[pi]) * r.size as f64;
    }
    (stab, birth)
}

/// Flat labels (-1 noise; clusters numbered by ascending condensed-tree id).
pub fn extract_labels(
    rows: &[Row],
    n: usize,
    method: Selection,
    allow_single_cluster: bool,
    epsilon: f64,
) -> Vec<i32> {
    if rows.is_empty() {
        // One point, or nothing: hdbscan itself refuses this; call everything noise.
        return vec![-1; n];
    }
    let max_id = rows.iter().map(|r| r.parent).max().unwrap_or(n as u32) as usize;
    let n_clusters = max_id - n + 1;
    let root = n as u32;
    let (mut stab, _birth) = stability(rows, n, n_clusters);
    // Cluster tree (rows whose child is a cluster), in row order.
    let mut children: Vec<Vec<u32>> = vec![Vec::new(); n_clusters];
    let mut parent_of = vec![u32::MAX; n_clusters];
    let mut child_lambda_c = vec![0.0f64; n_clusters];
    let mut has_cluster_tree = false;
    for r in rows {
        if r.size > 1 {
            has_cluster_tree = true;
            children[r.parent as usize - n].push(r.child);
            parent_of[r.child as usize - n] = r.parent;
            child_lambda_c[r.child as usize - n] = r.lambda;
        }
    }
    let descendants = |c: u32, out: &mut Vec<u32>| {
        out.clear();
        out.push(c);
        let mut i = 0;
        while i < out.len() {
            let x = out[i];
            out.extend_from_slice(&children[x as usize - n]);
            i += 1;
        }
    };
    // node_list: ids in decreasing order; root last (dropped unless allow_single_cluster).
    let mut node_list: Vec<u32> = (n as u32..=max_id as u32).rev().collect();
    if !allow_single_cluster {
        node_list.pop();
    }
    let mut is_cluster = vec![false; n_clusters];
    let mut in_list = vec![false; n_clusters];
    for &c in &node_list {
        is_cluster[c as usize - n] = true;
        in_list[c as usize - n] = true;
    }
    let mut scratch = Vec::new();
    match method {
        Selection::Eom => {
            for &node in &node_list {
                let ni = node as usize - n;
                // hdbscan keeps this sum in a C float.
                let mut sub: f32 = 0.0;
                for &ch in &children[ni] {
                    sub = (sub as f64 + stab[ch as usize - n]) as f32;
                }
                if sub as f64 > stab[ni] {
                    is_cluster[ni] = false;
                    stab[ni] = sub as f64;
                } else {
                    descendants(node, &mut scratch);
                    for &d in &scratch[1..] {
                        is_cluster[d as usize - n] = false;
                    }
                }
            }
            if epsilon != 0.0 && has_cluster_tree {
                let eom: Vec<u32> = node_list
                    .iter()
                    .copied()
                    .filter(|&c| is_cluster[c as usize - n])
                    .collect();
                let selected: Vec<u32> = if eom.len() == 1 && eom[0] == root {
                    if allow_single_cluster {
                        eom
                    } else {
                        Vec::new()
                    }
                } else {
                    epsilon_search(
                        &eom,
                        n,
                        &parent_of,
                        &child_lambda_c,
                        &children,
                        epsilon,
                        allow_single_cluster,
                        root,
                    )
                };
                for &c in &node_list {
                    is_cluster[c as usize - n] = false;
                }
                for c in selected {
                    if in_list[c as usize - n] {
                        is_cluster[c as usize - n] = true;
                    }
                }
            }
        }
        Selection::Leaf => {
            // Leaves in the order of `_get_leaves_from_dict` (a stack walk).
            let mut leaves = Vec::new();
            if has_cluster_tree {
                let mut stack = vec![root];
                while let Some(x) = stack.pop() {
                    let ch = &children[x as usize - n];
                    if ch.is_empty() {
                        leaves.push(x);
                    } else {
                        stack.extend_from_slice(ch);
                    }
                }
            }
            let mut keys_root_added = false;
            if leaves.is_empty() {
                keys_root_added = true;
            }
            let selected: Vec<u32> = if epsilon != 0.0 {
                // `set(leaves)` built from the stack-walk order.
                let mut desc = leaves.clone();
                desc.dedup();
                epsilon_search(
                    &desc,
                    n,
                    &parent_of,
                    &child_lambda_c,
                    &children,
                    epsilon,
                    allow_single_cluster,
                    root,
                )
            } else {
                leaves.clone()
            };
            for c in is_cluster.iter_mut() {
                *c = false;
            }
            if keys_root_added {
                in_list[0] = true;
            }
            for c in selected {
                if in_list[c as usize - n] {
                    is_cluster[c as usize - n] = true;
                }
            }
        }
    }
    // Labelling: nearest selected ancestor (inclusive); the root only as a single cluster.
    let selected: Vec<u32> = (0..n_clusters)
        .filter(|&i| is_cluster[i])
        .map(|i| (i + n) as u32)
        .collect();
    let mut label_of = vec![-1i32; n_clusters];
    for (k, &c) in selected.iter().enumerate() {
        label_of[c as usize - n] = k as i32;
    }
    // assigned[c] = nearest selected ancestor-or-self; parents have smaller ids.
    let mut assigned = vec![root; n_clusters];
    for i in 0..n_clusters {
        let c = (i + n) as u32;
        assigned[i] = if is_cluster[i] || c == root {
            c
        } else {
            let p = parent_of[i];
            if p == u32::MAX {
                root
            } else {
                assigned[p as usize - n]
            }
        };
    }
    let single_root = selected.len() == 1 && allow_single_cluster && selected[0] == root;
    let mut root_max_lambda = 0.0f64;
    for r in rows {
        if r.parent == root && r.lambda > root_max_lambda {
            root_max_lambda = r.lambda;
        }
    }
    let mut labels = vec![-1i32; n];
    for r in rows {
        if r.child as usize >= n {
            continue;
        }
        let a = assigned[r.parent as usize - n];
        labels[r.child as usize] = if a == root {
            if single_root {
                let keep = if epsilon != 0.0 {
                    r.lambda >= 1.0 / epsilon
                } else {
                    r.lambda >= root_max_lambda
                };
                if keep {
                    label_of[0]
                } else {
                    -1
                }
            } else {
                -1
            }
        } else {
            label_of[a as usize - n]
        };
    }
    labels
}

/// `_epsilon_search_fast` over `set(leaves)`, iterated in CPython's set order.
#[allow(clippy::too_many_arguments)]
fn epsilon_search(
    leaves_in_insert_order: &[u32],
    n: usize,
    parent_of: &[u32],
    child_lambda: &[f64],
    children: &[Vec<u32>],
    epsilon: f64,
    allow_single_cluster: bool,
    root: u32,
) -> Vec<u32> {
    let order = python_set_order(leaves_in_insert_order);
    let mut processed = vec![false; parent_of.len()];
    let mut selected = Vec::new();
    let mut stack = Vec::new();
    for leaf in order {
        let li = leaf as usize - n;
        let eps = 1.0 / child_lambda[li];
        if eps < epsilon {
            if !processed[li] {
                let up = traverse_upwards(
                    leaf,
                    n,
                    parent_of,
                    child_lambda,
                    epsilon,
                    allow_single_cluster,
                    root,
                );
                selected.push(up);
                stack.clear();
                stack.push(up);
                let mut i = 0;
                while i < stack.len() {
                    let x = stack[i];
                    if x != up {
                        processed[x as usize - n] = true;
                    }
                    stack.extend_from_slice(&children[x as usize - n]);
                    i += 1;
                }
            }
        } else {
            selected.push(leaf);
        }
    }
    selected
}

fn traverse_upwards(
    leaf: u32,
    n: usize,
    parent_of: &[u32],
    child_lambda: &[f64],
    epsilon: f64,
    allow_single_cluster: bool,
    root: u32,
) -> u32 {
    let mut cur = leaf;
    loop {
        let parent = parent_of[cur as usize - n];
        if parent == root {
            return if allow_single_cluster { parent } else { cur };
        }
        let parent_eps = 1.0 / child_lambda[parent as usize - n];
        if parent_eps > epsilon {
            return parent;
        }
        cur = parent;
    }
}
