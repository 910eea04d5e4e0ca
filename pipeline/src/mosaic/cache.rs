//! The warp table kept on disk with the calibration it was computed from:
//! building one costs a model evaluation per camera per sample (about a
//! second for the default scene), while the mapping changes only with the
//! calibration or the layout.
//!
//! A cached file holds its key, the full text of the layout and of every
//! camera model (so two calibrations never share a file, whatever the
//! file name's hash), and the table. A file that does not match, or does
//! not hold a table whose every tap lies inside its camera's planes, is
//! not used: the table is built again and the file replaced, with a
//! warning naming it. A cache that cannot be written costs only the next
//! start's build time, also with a warning.
//!
//! Folder: `NADIR_CACHE_DIR`, else `$XDG_CACHE_HOME/nadir`, else
//! `$HOME/.cache/nadir` ([`default_dir`]).

use std::hash::{Hash, Hasher};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use nadir_stitching::{MosaicCamera, MosaicLayout};

use super::table::{SampleTaps, TableCamera, WarpTable, FEATHER_PX, NO_CAMERA};
use crate::error::Error;

/// The file's first bytes.
const MAGIC: &[u8; 8] = b"NADIRWT\0";
/// Bumped whenever the table's contract or this format changes.
const FORMAT_VERSION: u32 = 1;

/// Where a table came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TableOrigin {
    /// Read from this cache file.
    Cached(PathBuf),
    /// Built, and written to this cache file.
    BuiltAndCached(PathBuf),
    /// Built; not cached (no folder, or it could not be written).
    Built,
}

/// The cache folder: `NADIR_CACHE_DIR`, else `$XDG_CACHE_HOME/nadir`,
/// else `$HOME/.cache/nadir`; `None` if none of them is set.
pub fn default_dir() -> Option<PathBuf> {
    let var = |name: &str| std::env::var_os(name).filter(|v| !v.is_empty()).map(PathBuf::from);
    var("NADIR_CACHE_DIR")
        .or_else(|| var("XDG_CACHE_HOME").map(|d| d.join("nadir")))
        .or_else(|| var("HOME").map(|d| d.join(".cache").join("nadir")))
}

/// The table of `cameras` into `layout`: from `dir`'s cache file if it
/// holds this calibration's, else built (and cached there).
pub fn load_or_build(
    layout: &MosaicLayout,
    cameras: &[MosaicCamera],
    dir: Option<&Path>,
) -> Result<(WarpTable, TableOrigin), Error> {
    let Some(dir) = dir else {
        return Ok((WarpTable::new(layout, cameras)?, TableOrigin::Built));
    };
    let key = cache_key(layout, cameras);
    let mut hasher = std::collections::hash_map::DefaultHasher::new();
    key.hash(&mut hasher);
    let path = dir.join(format!("mosaic-{:016x}.table", hasher.finish()));
    match read_table(&path, &key) {
        Ok(Some(table)) => return Ok((table, TableOrigin::Cached(path))),
        Ok(None) => {}
        Err(reason) => {
            tracing::warn!("mosaic table cache {}: {reason}; building it again", path.display())
        }
    }
    let table = WarpTable::new(layout, cameras)?;
    match write_table(&path, &key, &table) {
        Ok(()) => Ok((table, TableOrigin::BuiltAndCached(path))),
        Err(e) => {
            tracing::warn!("mosaic table cache {}: cannot write it: {e}", path.display());
            Ok((table, TableOrigin::Built))
        }
    }
}

/// Everything the table depends on, as text: the format, the feather,
/// the layout and each camera's full model.
fn cache_key(layout: &MosaicLayout, cameras: &[MosaicCamera]) -> String {
    let mut key = format!("nadir warp table v{FORMAT_VERSION}\nfeather {FEATHER_PX}\n{layout:?}\n");
    for camera in cameras {
        key.push_str(&format!("{camera:?}\n"));
    }
    key
}

fn write_table(path: &Path, key: &str, table: &WarpTable) -> std::io::Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let mut bytes =
        Vec::with_capacity(64 + key.len() + 12 * (table.luma.len() + table.chroma.len()));
    bytes.extend_from_slice(MAGIC);
    let word = |bytes: &mut Vec<u8>, v: u32| bytes.extend_from_slice(&v.to_le_bytes());
    word(&mut bytes, FORMAT_VERSION);
    word(&mut bytes, key.len() as u32);
    bytes.extend_from_slice(key.as_bytes());
    word(&mut bytes, table.width);
    word(&mut bytes, table.height);
    word(&mut bytes, table.cameras.len() as u32);
    for camera in &table.cameras {
        word(&mut bytes, camera.name.len() as u32);
        bytes.extend_from_slice(camera.name.as_bytes());
        word(&mut bytes, camera.width);
        word(&mut bytes, camera.height);
    }
    for taps in [&table.luma, &table.chroma] {
        word(&mut bytes, taps.len() as u32);
        for t in taps.iter() {
            for v in [t.a, t.b, t.mix] {
                word(&mut bytes, v);
            }
        }
    }
    // Written whole, then renamed: a reader never sees half a file.
    let partial = path.with_extension(format!("partial-{}", std::process::id()));
    let mut file = std::fs::File::create(&partial)?;
    file.write_all(&bytes)?;
    file.sync_all()?;
    std::fs::rename(&partial, path)
}

/// The cached table under `key`: `Ok(None)` if there is no file, `Err`
/// with the reason if there is one that cannot be used.
fn read_table(path: &Path, key: &str) -> Result<Option<WarpTable>, String> {
    let mut bytes = Vec::new();
    match std::fs::File::open(path) {
        Ok(mut file) => file.read_to_end(&mut bytes).map_err(|e| e.to_string())?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(e.to_string()),
    };
    let mut reader = Reader { bytes: &bytes, at: 0 };
    if reader.take(MAGIC.len())? != MAGIC {
        return Err("not a nadir warp table".into());
    }
    let version = reader.word()?;
    if version != FORMAT_VERSION {
        return Err(format!("format {version}, this build reads {FORMAT_VERSION}"));
    }
    let key_len = reader.word()? as usize;
    if reader.take(key_len)? != key.as_bytes() {
        // Another calibration whose key hashed alike: not ours.
        return Err("it holds another calibration's table".into());
    }
    let (width, height) = (reader.word()?, reader.word()?);
    let count = reader.word()? as usize;
    if count == 0 || count > NO_CAMERA as usize || width % 2 == 1 || height % 2 == 1 {
        return Err("its header is corrupt".into());
    }
    let mut cameras = Vec::with_capacity(count);
    for _ in 0..count {
        let name_len = reader.word()? as usize;
        let name = String::from_utf8(reader.take(name_len)?.to_vec())
            .map_err(|_| "a camera name is not UTF-8".to_string())?;
        cameras.push(TableCamera { name, width: reader.word()?, height: reader.word()? });
    }
    let luma = reader.taps((width as usize) * (height as usize))?;
    let chroma = reader.taps((width as usize / 2) * (height as usize / 2))?;
    if reader.at != bytes.len() {
        return Err("it has trailing bytes".into());
    }
    let table = WarpTable::from_taps(width, height, cameras, luma, chroma);
    check_taps(&table)?;
    Ok(Some(table))
}

/// Every tap of `table` names one of its cameras, weighs at most 256 and
/// reads inside that camera's planes (the warp indexes without checks
/// beyond the slices').
fn check_taps(table: &WarpTable) -> Result<(), String> {
    let planes = [(&table.luma, 1), (&table.chroma, 2)];
    for (taps, scale) in planes {
        for (index, t) in taps.iter().enumerate() {
            let fault = || Err(format!("sample {index} has a tap outside its camera"));
            if t.weight_a() > 256 {
                return fault();
            }
            for (camera, at) in t.cameras().into_iter().zip([t.a, t.b]) {
                if camera == NO_CAMERA {
                    continue;
                }
                let Some(cam) = table.cameras.get(camera as usize) else { return fault() };
                let (w, h) = (cam.width / scale, cam.height / scale);
                let inside = |q4: u32, n: u32| {
                    let (whole, frac) = (q4 >> 4, q4 & 15);
                    whole < n && (frac == 0 || whole + 1 < n)
                };
                if !inside(at & 0xffff, w) || !inside(at >> 16, h) {
                    return fault();
                }
            }
        }
    }
    Ok(())
}

/// A cursor over a cache file's bytes.
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        let end = self.at.checked_add(n).filter(|&end| end <= self.bytes.len());
        let end = end.ok_or_else(|| "it is truncated".to_string())?;
        let slice = &self.bytes[self.at..end];
        self.at = end;
        Ok(slice)
    }

    fn word(&mut self) -> Result<u32, String> {
        let bytes = self.take(4)?;
        Ok(u32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]]))
    }

    fn taps(&mut self, expected: usize) -> Result<Vec<SampleTaps>, String> {
        let count = self.word()? as usize;
        if count != expected {
            return Err(format!("{count} samples where the size needs {expected}"));
        }
        let raw = self.take(count.checked_mul(12).ok_or("it is truncated")?)?;
        Ok(raw
            .chunks_exact(12)
            .map(|c| {
                let w = |i: usize| u32::from_le_bytes([c[i], c[i + 1], c[i + 2], c[i + 3]]);
                SampleTaps { a: w(0), b: w(4), mix: w(8) }
            })
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use nadir_stitching::camera::PlumbBob;

    use super::*;
    use crate::mosaic::testkit::{barrel, camera};

    /// A fresh folder, removed when dropped.
    struct TempDir(PathBuf);

    impl TempDir {
        fn new(name: &str) -> Self {
            let dir = std::env::temp_dir().join(format!("nadir-{name}-{}", std::process::id()));
            let _ = std::fs::remove_dir_all(&dir);
            std::fs::create_dir_all(&dir).unwrap();
            Self(dir)
        }

        fn path(&self) -> &Path {
            &self.0
        }
    }

    impl Drop for TempDir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    fn rig() -> (MosaicLayout, Vec<MosaicCamera>) {
        let cameras: Vec<MosaicCamera> = [
            camera([1.0, 0.75, 2.0], 0.02, [0.01, 0.0], [160, 90], 105.0, barrel()),
            camera([2.4, 0.75, 2.0], -0.03, [0.0, -0.01], [160, 90], 105.0, PlumbBob::NONE),
        ]
        .iter()
        .enumerate()
        .map(|(i, c)| MosaicCamera::from_camera(&format!("cam{i}"), c).unwrap())
        .collect();
        let layout = MosaicLayout::around_cameras(&cameras, 0.02, 0.05).unwrap();
        (layout, cameras)
    }

    #[test]
    fn a_cached_table_is_the_built_one_and_another_calibration_misses() {
        let dir = TempDir::new("cache-hit");
        let (layout, cameras) = rig();
        let (built, origin) = load_or_build(&layout, &cameras, Some(dir.path())).unwrap();
        let TableOrigin::BuiltAndCached(path) = origin else { panic!("{origin:?}") };
        let (cached, origin) = load_or_build(&layout, &cameras, Some(dir.path())).unwrap();
        assert_eq!(origin, TableOrigin::Cached(path.clone()));
        assert_eq!(cached, built);
        assert_eq!(built, WarpTable::new(&layout, &cameras).unwrap());
        // A camera moved by a millimetre is another calibration: built anew.
        let moved = [
            MosaicCamera::from_camera(
                "cam0",
                &camera([1.001, 0.75, 2.0], 0.02, [0.01, 0.0], [160, 90], 105.0, barrel()),
            )
            .unwrap(),
            cameras[1].clone(),
        ];
        let (_, origin) = load_or_build(&layout, &moved, Some(dir.path())).unwrap();
        assert!(matches!(&origin, TableOrigin::BuiltAndCached(p) if *p != path), "{origin:?}");
        let (_, origin) = load_or_build(&layout, &cameras, None).unwrap();
        assert_eq!(origin, TableOrigin::Built);
    }

    #[test]
    fn a_corrupt_or_truncated_cache_file_is_built_again_not_used() {
        let dir = TempDir::new("cache-corrupt");
        let (layout, cameras) = rig();
        let (built, origin) = load_or_build(&layout, &cameras, Some(dir.path())).unwrap();
        let TableOrigin::BuiltAndCached(path) = origin else { panic!("{origin:?}") };
        let good = std::fs::read(&path).unwrap();
        let key = cache_key(&layout, &cameras);
        // Truncated, a tap pointed outside its camera, another key.
        let mut outside = good.clone();
        let first_tap = good.len() - 12 * (built.luma.len() + built.chroma.len()) - 4;
        outside[first_tap..first_tap + 4].copy_from_slice(&u32::MAX.to_le_bytes());
        outside[first_tap + 8..first_tap + 12].copy_from_slice(&0u32.to_le_bytes());
        for (bad, why) in [
            (good[..good.len() - 5].to_vec(), "truncated"),
            (outside, "outside its camera"),
            (b"NADIRWT\0\x07\0\0\0".to_vec(), "format 7"),
            (b"garbage".to_vec(), "truncated"),
        ] {
            std::fs::write(&path, &bad).unwrap();
            let err = read_table(&path, &key).unwrap_err();
            assert!(err.contains(why), "{why}: {err}");
            let (table, origin) = load_or_build(&layout, &cameras, Some(dir.path())).unwrap();
            assert_eq!(origin, TableOrigin::BuiltAndCached(path.clone()));
            assert_eq!(table, built);
        }
        assert_eq!(std::fs::read(&path).unwrap(), good, "the file is replaced by a good one");
    }

    #[test]
    fn an_unwritable_cache_folder_only_costs_the_cache() {
        let dir = TempDir::new("cache-unwritable");
        let blocker = dir.path().join("file");
        std::fs::write(&blocker, b"not a folder").unwrap();
        let (layout, cameras) = rig();
        let (table, origin) = load_or_build(&layout, &cameras, Some(&blocker.join("sub"))).unwrap();
        assert_eq!(origin, TableOrigin::Built);
        assert_eq!(table.cameras.len(), 2);
    }
}
