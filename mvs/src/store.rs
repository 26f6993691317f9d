//! Disk-backed working data of densification: the views' images at the working size and their
//! depth maps live in a scratch folder; a cache bounded in bytes keeps the recently used ones
//! in memory.
//!
//! Memory model: densification never holds every image or depth map. Each image is decoded
//! once, resampled to the working size and written to the scratch folder as raw arrays (grey
//! f32 + mask, and the colours separately); each depth map is written when its PatchMatch run
//! ends. A run loads what it needs (its reference, its sources) through the cache, whose total
//! stays under its budget apart from the entries in use; entries are evicted least recently
//! used first. Views are processed in model order, which for a turntable capture keeps the
//! sources of nearby references in the cache.

use std::collections::HashMap;
use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use crate::{DepthMap, MvsError, ViewImage};

/// What a cache entry is: one kind of array per view.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) enum Key {
    /// Grey levels and mask at the working size (no colours).
    Grey(usize),
    /// Grey levels and mask at half the working size.
    HalfGrey(usize),
    /// Colours at the working size.
    Rgb(usize),
    /// The depth map of a pass, all fields.
    Map(Pass, usize),
    /// The depth map of a pass, depth only (normals and costs empty).
    Depth(Pass, usize),
}

/// The PatchMatch passes whose maps are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) enum Pass {
    Photometric,
    Geometric,
}

impl Pass {
    fn tag(self) -> &'static str {
        match self {
            Self::Photometric => "photometric",
            Self::Geometric => "geometric",
        }
    }
}

/// A cached value.
#[derive(Clone)]
pub(crate) enum Entry {
    Image(Arc<ViewImage>),
    Rgb(Arc<Vec<[u8; 3]>>),
    Map(Arc<DepthMap>),
}

impl Entry {
    fn bytes(&self) -> usize {
        match self {
            Self::Image(i) => image_bytes(i),
            Self::Rgb(c) => c.len() * 3,
            Self::Map(m) => map_bytes(m),
        }
    }
}

pub(crate) fn image_bytes(i: &ViewImage) -> usize {
    i.gray.len() * 4 + i.rgb.len() * 3 + i.mask.as_ref().map_or(0, |m| m.len())
}

pub(crate) fn map_bytes(m: &DepthMap) -> usize {
    m.depth.len() * 4 + m.normal.len() * 12 + m.cost.len() * 4
}

struct Slot {
    entry: Entry,
    bytes: usize,
    last_used: u64,
}

#[derive(Default)]
struct CacheState {
    slots: HashMap<Key, Slot>,
    total: usize,
    clock: u64,
    peak: usize,
}

/// Whether someone besides the cache holds the entry (it cannot be freed by evicting it).
fn in_use(entry: &Entry) -> bool {
    match entry {
        Entry::Image(a) => Arc::strong_count(a) > 1,
        Entry::Rgb(a) => Arc::strong_count(a) > 1,
        Entry::Map(a) => Arc::strong_count(a) > 1,
    }
}

/// The scratch folder and the cache over it.
pub(crate) struct Store {
    dir: PathBuf,
    /// Removes the folder on drop when the store made it.
    _temp: Option<TempDir>,
    budget: usize,
    state: Mutex<CacheState>,
}

/// A folder removed (with its content) when dropped.
pub(crate) struct TempDir(PathBuf);

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

impl std::fmt::Debug for Store {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Store")
            .field("dir", &self.dir)
            .field("budget", &self.budget)
            .finish_non_exhaustive()
    }
}

impl Store {
    /// A store in `dir` (created; removed with its files when the store is dropped).
    pub(crate) fn new(dir: PathBuf, budget_bytes: usize) -> Result<Self, MvsError> {
        std::fs::create_dir_all(&dir).map_err(|e| MvsError::io(&dir, e))?;
        Ok(Self {
            _temp: Some(TempDir(dir.clone())),
            dir,
            budget: budget_bytes,
            state: Mutex::new(CacheState::default()),
        })
    }

    /// Largest number of bytes the cache held at once.
    pub(crate) fn peak_bytes(&self) -> usize {
        self.state.lock().map(|s| s.peak).unwrap_or(0)
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    fn image_path(&self, view: usize) -> PathBuf {
        self.path(&format!("image_{view:05}.raw"))
    }

    fn map_path(&self, pass: Pass, view: usize) -> PathBuf {
        self.path(&format!("map_{}_{view:05}.raw", pass.tag()))
    }

    /// The cached entry of `key`, or `load`'s result, cached. Loading happens outside the
    /// lock, so two threads may load the same entry at once; the first insert wins.
    fn get(
        &self,
        key: Key,
        load: impl FnOnce() -> Result<Entry, MvsError>,
    ) -> Result<Entry, MvsError> {
        if let Ok(mut s) = self.state.lock() {
            s.clock += 1;
            let now = s.clock;
            if let Some(slot) = s.slots.get_mut(&key) {
                slot.last_used = now;
                return Ok(slot.entry.clone());
            }
        }
        let entry = load()?;
        let bytes = entry.bytes();
        let Ok(mut s) = self.state.lock() else {
            return Ok(entry);
        };
        s.clock += 1;
        let now = s.clock;
        if let Some(slot) = s.slots.get_mut(&key) {
            slot.last_used = now;
            return Ok(slot.entry.clone());
        }
        s.total += bytes;
        s.slots.insert(
            key,
            Slot {
                entry: entry.clone(),
                bytes,
                last_used: now,
            },
        );
        // Evict the least recently used entries nobody else holds until under budget.
        while s.total > self.budget {
            let victim = s
                .slots
                .iter()
                .filter(|(k, slot)| **k != key && !in_use(&slot.entry))
                .min_by_key(|(_, slot)| slot.last_used)
                .map(|(k, _)| *k);
            let Some(victim) = victim else { break };
            if let Some(slot) = s.slots.remove(&victim) {
                s.total -= slot.bytes;
            }
        }
        s.peak = s.peak.max(s.total);
        Ok(entry)
    }

    /// Drops every cached entry of a kind (after its last use).
    pub(crate) fn forget(&self, keep: impl Fn(&Key) -> bool) {
        if let Ok(mut s) = self.state.lock() {
            let before: usize = s.total;
            let mut freed = 0;
            s.slots.retain(|k, slot| {
                let kept = keep(k);
                if !kept {
                    freed += slot.bytes;
                }
                kept
            });
            s.total = before - freed;
        }
    }

    /// Stores a view's image (grey, colours, mask) at the working size.
    pub(crate) fn put_image(&self, view: usize, image: &ViewImage) -> Result<(), MvsError> {
        let path = self.image_path(view);
        write_file(&path, |w| {
            write_u32s(w, &[image.width, image.height, image.mask.is_some() as u32])?;
            write_f32s(w, &image.gray)?;
            let mut buf = Vec::with_capacity(image.rgb.len() * 3);
            for c in &image.rgb {
                buf.extend_from_slice(c);
            }
            w.write_all(&buf)?;
            if let Some(m) = &image.mask {
                let bytes: Vec<u8> = m.iter().map(|&b| b as u8).collect();
                w.write_all(&bytes)?;
            }
            Ok(())
        })
    }

    /// Grey levels and mask of a view at the working size (colours left empty).
    pub(crate) fn grey(&self, view: usize) -> Result<Arc<ViewImage>, MvsError> {
        let entry = self.get(Key::Grey(view), || {
            let path = self.image_path(view);
            read_file(&path, |r| {
                let [w, h, has_mask] = read_u32s::<3>(r)?;
                let n = w as usize * h as usize;
                let gray = read_f32s(r, n)?;
                let mask = if has_mask != 0 {
                    r.seek(SeekFrom::Current(3 * n as i64))?;
                    Some(read_bytes(r, n)?.into_iter().map(|b| b != 0).collect())
                } else {
                    None
                };
                Ok(Entry::Image(Arc::new(ViewImage {
                    width: w,
                    height: h,
                    gray,
                    rgb: Vec::new(),
                    mask,
                })))
            })
        })?;
        match entry {
            Entry::Image(i) => Ok(i),
            _ => Err(MvsError::InvalidScene(
                "cache entry of the wrong kind".into(),
            )),
        }
    }

    /// The half-size grey image of a view (the coarse level), made from the working one.
    pub(crate) fn half_grey(
        &self,
        view: usize,
        half: impl FnOnce(&ViewImage) -> ViewImage,
    ) -> Result<Arc<ViewImage>, MvsError> {
        let entry = self.get(Key::HalfGrey(view), || {
            let full = self.grey(view)?;
            Ok(Entry::Image(Arc::new(half(&full))))
        })?;
        match entry {
            Entry::Image(i) => Ok(i),
            _ => Err(MvsError::InvalidScene(
                "cache entry of the wrong kind".into(),
            )),
        }
    }

    /// Colours of a view at the working size.
    pub(crate) fn rgb(&self, view: usize) -> Result<Arc<Vec<[u8; 3]>>, MvsError> {
        let entry = self.get(Key::Rgb(view), || {
            let path = self.image_path(view);
            read_file(&path, |r| {
                let [w, h, _] = read_u32s::<3>(r)?;
                let n = w as usize * h as usize;
                r.seek(SeekFrom::Current(4 * n as i64))?;
                let bytes = read_bytes(r, 3 * n)?;
                let rgb = bytes.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
                Ok(Entry::Rgb(Arc::new(rgb)))
            })
        })?;
        match entry {
            Entry::Rgb(c) => Ok(c),
            _ => Err(MvsError::InvalidScene(
                "cache entry of the wrong kind".into(),
            )),
        }
    }

    /// Stores the depth map of a pass.
    pub(crate) fn put_map(&self, pass: Pass, view: usize, map: &DepthMap) -> Result<(), MvsError> {
        let path = self.map_path(pass, view);
        write_file(&path, |w| {
            write_u32s(w, &[map.width, map.height])?;
            write_f32s(w, &map.depth)?;
            write_f32s(w, &map.cost)?;
            let flat: Vec<f32> = map.normal.iter().flatten().copied().collect();
            write_f32s(w, &flat)
        })
    }

    /// The depth map of a pass, every field.
    pub(crate) fn map(&self, pass: Pass, view: usize) -> Result<Arc<DepthMap>, MvsError> {
        self.load_map(Key::Map(pass, view), pass, view, true)
    }

    /// The depth map of a pass with its depths only (enough for geometric consistency).
    pub(crate) fn depth(&self, pass: Pass, view: usize) -> Result<Arc<DepthMap>, MvsError> {
        self.load_map(Key::Depth(pass, view), pass, view, false)
    }

    fn load_map(
        &self,
        key: Key,
        pass: Pass,
        view: usize,
        all: bool,
    ) -> Result<Arc<DepthMap>, MvsError> {
        let entry = self.get(key, || {
            let path = self.map_path(pass, view);
            read_file(&path, |r| {
                let [w, h] = read_u32s::<2>(r)?;
                let n = w as usize * h as usize;
                let depth = read_f32s(r, n)?;
                let (cost, normal) = if all {
                    let cost = read_f32s(r, n)?;
                    let flat = read_f32s(r, 3 * n)?;
                    let normal = flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
                    (cost, normal)
                } else {
                    (Vec::new(), Vec::new())
                };
                Ok(Entry::Map(Arc::new(DepthMap {
                    width: w,
                    height: h,
                    depth,
                    normal,
                    cost,
                })))
            })
        })?;
        match entry {
            Entry::Map(m) => Ok(m),
            _ => Err(MvsError::InvalidScene(
                "cache entry of the wrong kind".into(),
            )),
        }
    }

    /// Removes the stored maps of a pass (after their last use).
    pub(crate) fn remove_maps(&self, pass: Pass, views: usize) {
        self.forget(|k| !matches!(k, Key::Map(p, _) | Key::Depth(p, _) if *p == pass));
        for v in 0..views {
            let _ = std::fs::remove_file(self.map_path(pass, v));
        }
    }
}

fn write_file(
    path: &Path,
    body: impl FnOnce(&mut BufWriter<File>) -> std::io::Result<()>,
) -> Result<(), MvsError> {
    let result = (|| {
        let mut w = BufWriter::with_capacity(1 << 20, File::create(path)?);
        body(&mut w)?;
        w.flush()
    })();
    // A scratch file (removed at the end of the stage), so no rename; a full disk still says so.
    result.map_err(|e| sherd_io::WriteError::new(path, e).into())
}

fn read_file(
    path: &Path,
    body: impl FnOnce(&mut BufReader<File>) -> std::io::Result<Entry>,
) -> Result<Entry, MvsError> {
    let result = (|| {
        let mut r = BufReader::with_capacity(1 << 20, File::open(path)?);
        body(&mut r)
    })();
    result.map_err(|e| MvsError::io(path, e))
}

fn write_u32s(w: &mut impl Write, values: &[u32]) -> std::io::Result<()> {
    for v in values {
        w.write_all(&v.to_le_bytes())?;
    }
    Ok(())
}

fn write_f32s(w: &mut impl Write, values: &[f32]) -> std::io::Result<()> {
    // In chunks: one conversion buffer of bounded size.
    let mut buf = Vec::with_capacity(4 * 65536);
    for chunk in values.chunks(65536) {
        buf.clear();
        for v in chunk {
            buf.extend_from_slice(&v.to_le_bytes());
        }
        w.write_all(&buf)?;
    }
    Ok(())
}

fn read_u32s<const N: usize>(r: &mut impl Read) -> std::io::Result<[u32; N]> {
    let mut out = [0u32; N];
    for v in &mut out {
        let mut b = [0u8; 4];
        r.read_exact(&mut b)?;
        *v = u32::from_le_bytes(b);
    }
    Ok(out)
}

fn read_bytes(r: &mut impl Read, n: usize) -> std::io::Result<Vec<u8>> {
    let mut buf = vec![0u8; n];
    r.read_exact(&mut buf)?;
    Ok(buf)
}

fn read_f32s(r: &mut impl Read, n: usize) -> std::io::Result<Vec<f32>> {
    let mut out = Vec::with_capacity(n);
    let mut buf = vec![0u8; 4 * 65536.min(n.max(1))];
    let mut left = n;
    while left > 0 {
        let k = left.min(65536);
        r.read_exact(&mut buf[..4 * k])?;
        out.extend(
            buf[..4 * k]
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])),
        );
        left -= k;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(w: u32, h: u32, mask: bool) -> ViewImage {
        let n = (w * h) as usize;
        ViewImage {
            width: w,
            height: h,
            gray: (0..n).map(|i| i as f32 * 0.5).collect(),
            rgb: (0..n).map(|i| [i as u8, (i * 3) as u8, 7]).collect(),
            mask: mask.then(|| (0..n).map(|i| i % 3 == 0).collect()),
        }
    }

    fn map(w: u32, h: u32) -> DepthMap {
        let n = (w * h) as usize;
        DepthMap {
            width: w,
            height: h,
            depth: (0..n).map(|i| 1.0 + i as f32).collect(),
            normal: (0..n).map(|i| [i as f32, -1.0, 0.25]).collect(),
            cost: (0..n).map(|i| i as f32 / n as f32).collect(),
        }
    }

    #[test]
    fn images_and_maps_round_trip() {
        let dir = std::env::temp_dir().join(format!("sherd_store_rt_{}", std::process::id()));
        let store = Store::new(dir.clone(), 1 << 30).unwrap();
        for (v, mask) in [(0, true), (1, false)] {
            let img = image(7, 5, mask);
            store.put_image(v, &img).unwrap();
            let grey = store.grey(v).unwrap();
            assert_eq!(grey.gray, img.gray);
            assert_eq!(grey.mask, img.mask);
            assert!(grey.rgb.is_empty());
            assert_eq!(*store.rgb(v).unwrap(), img.rgb);
        }
        let m = map(6, 4);
        store.put_map(Pass::Photometric, 3, &m).unwrap();
        assert_eq!(*store.map(Pass::Photometric, 3).unwrap(), m);
        let d = store.depth(Pass::Photometric, 3).unwrap();
        assert_eq!(d.depth, m.depth);
        assert!(d.normal.is_empty() && d.cost.is_empty());
        store.remove_maps(Pass::Photometric, 4);
        assert!(store.map(Pass::Photometric, 3).is_err());
        drop(store);
        assert!(
            !dir.exists(),
            "the scratch folder is removed with the store"
        );
    }

    #[test]
    fn cache_stays_within_budget_except_entries_in_use() {
        let dir = std::env::temp_dir().join(format!("sherd_store_lru_{}", std::process::id()));
        let one = map_bytes(&map(10, 10));
        let store = Store::new(dir, 3 * one).unwrap();
        for v in 0..8 {
            store.put_map(Pass::Geometric, v, &map(10, 10)).unwrap();
        }
        // Holding two maps, load six more: the cache may exceed its budget only by what is held.
        let held = [
            store.map(Pass::Geometric, 0).unwrap(),
            store.map(Pass::Geometric, 1).unwrap(),
        ];
        for v in 2..8 {
            store.map(Pass::Geometric, v).unwrap();
        }
        assert!(store.peak_bytes() <= 3 * one, "peak {}", store.peak_bytes());
        // The held ones survived eviction: same allocation returned.
        assert!(Arc::ptr_eq(
            &held[0],
            &store.map(Pass::Geometric, 0).unwrap()
        ));
    }
}
