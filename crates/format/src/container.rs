//! The container shared by every artifact. Byte table: `schemas/artifact.md`.
//!
//! ```text
//! offset size field
//!      0    8 magic          b"ZONALART"
//!      8    8 kind           ASCII, NUL-padded: ELEMENTS, FACTORS, SOLUTION
//!     16    4 version        u32, the kind's format version
//!     20    4 byte_order     u32 0x01020304 (bytes 04 03 02 01: little-endian)
//!     24    8 meta_offset    u64, always 128
//!     32    8 meta_len       u64, bytes of UTF-8 JSON metadata
//!     40    8 data_offset    u64, multiple of 256
//!     48    8 file_len       u64, total file length
//!     56   32 input_hash     SHA-256 of the inputs and settings
//!     88    4 data_crc32     CRC-32 (IEEE) of bytes data_offset..file_len
//!     92   36 reserved       zero
//! ```
//! Each section starts at a multiple of 256 bytes, at the absolute offset the metadata gives.

use crate::error::{FormatError, FormatErrorKind};
use crate::hash::InputHash;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The magic bytes at offset 0 of every artifact.
pub const MAGIC: &[u8; 8] = b"ZONALART";
/// Size of the fixed header.
pub const HEADER_LEN: u64 = 128;
/// Alignment of every data section.
pub const ALIGN: u64 = 256;
const BOM: u32 = 0x0102_0304;

// Mapped sections are cast to typed slices in place, which is only right on little-endian hosts.
#[cfg(target_endian = "big")]
compile_error!("zonal maps its little-endian artifacts in place and builds on little-endian hosts only");

/// The kinds of artifact, each made by one stage.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "SCREAMING_SNAKE_CASE")]
pub enum Kind {
    /// Patches and zones, made by zonal-voxelize.
    Elements,
    /// Exchange factors, made by zonal-formfactors.
    Factors,
    /// Radiosities of one band, made by zonal-solve.
    Solution,
    /// The direct light at nodes finer than the elements, made by zonal-bake.
    Bake,
}

impl Kind {
    /// All kinds.
    pub const ALL: [Kind; 4] = [Kind::Elements, Kind::Factors, Kind::Solution, Kind::Bake];
    /// The 8-byte tag in the header.
    pub fn tag(self) -> [u8; 8] {
        let mut t = [0u8; 8];
        let s = self.name().as_bytes();
        t[..s.len()].copy_from_slice(s);
        t
    }
    /// The name in the header.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Elements => "ELEMENTS",
            Kind::Factors => "FACTORS",
            Kind::Solution => "SOLUTION",
            Kind::Bake => "BAKE",
        }
    }
    /// The format version this build writes and reads.
    pub fn version(self) -> u32 {
        match self {
            Kind::Elements => 1,
            Kind::Factors => 1,
            Kind::Solution => 2,
            Kind::Bake => 1,
        }
    }
    /// The tool that writes this kind (named in error messages, see [`crate::hints`]).
    pub fn producer(self) -> &'static str {
        match self {
            Kind::Elements => "zonal-voxelize",
            Kind::Factors => "zonal-formfactors",
            Kind::Solution => "zonal-solve",
            Kind::Bake => "zonal-bake",
        }
    }
    fn from_tag(t: &[u8]) -> Option<Kind> {
        Kind::ALL.into_iter().find(|k| k.tag() == t)
    }
}

impl std::fmt::Display for Kind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Element type of a section; all little-endian.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Dtype {
    /// IEEE 754 binary32 (numpy `<f4`).
    F32,
    /// IEEE 754 binary64 (numpy `<f8`).
    F64,
    /// Unsigned 32-bit integer (numpy `<u4`).
    U32,
    /// Byte (numpy `u1`).
    U8,
}

impl Dtype {
    /// Bytes per element.
    pub fn size(self) -> usize {
        match self {
            Dtype::F32 | Dtype::U32 => 4,
            Dtype::F64 => 8,
            Dtype::U8 => 1,
        }
    }
}

/// One section as listed in the metadata.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SectionInfo {
    /// Section name.
    pub name: String,
    /// Element type.
    pub dtype: Dtype,
    /// Shape, C order (last index fastest).
    pub shape: Vec<u64>,
    /// Absolute byte offset (multiple of 256).
    pub offset: u64,
    /// Length in bytes.
    pub bytes: u64,
}

/// The JSON metadata block.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Meta {
    /// Kind name (repeats the header).
    pub kind: Kind,
    /// Format version (repeats the header).
    pub version: u32,
    /// The tool and version that wrote it, e.g. `zonal-voxelize 0.1.0`.
    pub writer: String,
    /// Input hash as hex (repeats the header).
    pub input_hash: String,
    /// Band names.
    pub bands: Vec<String>,
    /// The sections, in file order.
    pub sections: Vec<SectionInfo>,
    /// Kind-specific fields.
    pub info: serde_json::Value,
}

/// Borrowed data of one section to be written.
pub enum Data<'a> {
    /// f32 values.
    F32(&'a [f32]),
    /// f64 values.
    F64(&'a [f64]),
    /// u32 values.
    U32(&'a [u32]),
    /// bytes.
    U8(&'a [u8]),
}

impl Data<'_> {
    fn dtype(&self) -> Dtype {
        match self {
            Data::F32(_) => Dtype::F32,
            Data::F64(_) => Dtype::F64,
            Data::U32(_) => Dtype::U32,
            Data::U8(_) => Dtype::U8,
        }
    }
    fn len(&self) -> usize {
        match self {
            Data::F32(v) => v.len(),
            Data::F64(v) => v.len(),
            Data::U32(v) => v.len(),
            Data::U8(v) => v.len(),
        }
    }
    fn write_le(&self, w: &mut impl Write, crc: &mut crc32fast::Hasher) -> std::io::Result<()> {
        // Convert in chunks so that a large matrix is never copied whole.
        let mut buf = Vec::with_capacity(1 << 16);
        macro_rules! emit {
            ($v:expr) => {
                for chunk in $v.chunks(8192) {
                    buf.clear();
                    for x in chunk {
                        buf.extend_from_slice(&x.to_le_bytes());
                    }
                    crc.update(&buf);
                    w.write_all(&buf)?;
                }
            };
        }
        match self {
            Data::F32(v) => emit!(v),
            Data::F64(v) => emit!(v),
            Data::U32(v) => emit!(v),
            Data::U8(v) => {
                crc.update(v);
                w.write_all(v)?;
            }
        }
        Ok(())
    }
}

fn write_zeros(w: &mut impl Write, mut n: u64) -> std::io::Result<()> {
    let zeros = [0u8; 4096];
    while n > 0 {
        let k = n.min(4096);
        w.write_all(&zeros[..k as usize])?;
        n -= k;
    }
    Ok(())
}

fn align_up(x: u64) -> u64 {
    x.div_ceil(ALIGN) * ALIGN
}

/// Collects sections and writes an artifact atomically.
pub struct ArtifactWriter<'a> {
    kind: Kind,
    writer: String,
    input_hash: InputHash,
    bands: Vec<String>,
    info: serde_json::Value,
    sections: Vec<(String, Vec<u64>, Data<'a>)>,
}

impl<'a> ArtifactWriter<'a> {
    /// A writer for `kind`, made by `writer` (tool name and version) from inputs hashing to `input_hash`.
    pub fn new(kind: Kind, writer: &str, input_hash: InputHash, bands: &[String]) -> Self {
        ArtifactWriter { kind, writer: writer.into(), input_hash, bands: bands.to_vec(), info: serde_json::json!({}), sections: vec![] }
    }
    /// Sets the kind-specific metadata.
    pub fn info(&mut self, info: serde_json::Value) -> &mut Self {
        self.info = info;
        self
    }
    /// Adds a section. `shape`'s product must equal the number of values.
    pub fn section(&mut self, name: &str, shape: &[u64], data: Data<'a>) -> &mut Self {
        assert_eq!(shape.iter().product::<u64>(), data.len() as u64, "section {name}: shape {shape:?} does not match {} values", data.len());
        self.sections.push((name.into(), shape.to_vec(), data));
        self
    }

    fn layout(&self) -> (Meta, Vec<u8>, u64) {
        // The metadata's length depends on the offsets, which depend on the metadata's length:
        // iterate until the data offset is stable (twice suffices in practice).
        let mut data_offset = align_up(HEADER_LEN + 1024);
        loop {
            let mut off = data_offset;
            let mut infos = vec![];
            for (name, shape, data) in &self.sections {
                let bytes = (data.len() * data.dtype().size()) as u64;
                infos.push(SectionInfo { name: name.clone(), dtype: data.dtype(), shape: shape.clone(), offset: off, bytes });
                off = align_up(off + bytes);
            }
            let meta = Meta {
                kind: self.kind,
                version: self.kind.version(),
                writer: self.writer.clone(),
                input_hash: self.input_hash.hex(),
                bands: self.bands.clone(),
                sections: infos,
                info: self.info.clone(),
            };
            let json = serde_json::to_vec_pretty(&meta).expect("metadata serialises");
            let need = align_up(HEADER_LEN + json.len() as u64);
            if need <= data_offset {
                return (meta, json, data_offset);
            }
            data_offset = need;
        }
    }

    /// Writes the artifact to `path` (temporary file, then rename), uncommitted until its report
    /// is written ([`crate::atomic`]'s protocol: [`crate::report::Report::write`] commits it).
    pub fn write(&self, path: &Path) -> Result<(), FormatError> {
        let (meta, json, data_offset) = self.layout();
        let file_len = meta.sections.last().map_or(data_offset, |s| s.offset + s.bytes);
        let res: Result<(), std::io::Error> = crate::atomic::write_artifact_atomic(path, |w| {
            // Data first into the CRC, but the header comes first in the file: write a header
            // with a zero CRC, then patch it after the data (the file is seekable).
            let mut header = [0u8; HEADER_LEN as usize];
            header[0..8].copy_from_slice(MAGIC);
            header[8..16].copy_from_slice(&self.kind.tag());
            header[16..20].copy_from_slice(&self.kind.version().to_le_bytes());
            header[20..24].copy_from_slice(&BOM.to_le_bytes());
            header[24..32].copy_from_slice(&HEADER_LEN.to_le_bytes());
            header[32..40].copy_from_slice(&(json.len() as u64).to_le_bytes());
            header[40..48].copy_from_slice(&data_offset.to_le_bytes());
            header[48..56].copy_from_slice(&file_len.to_le_bytes());
            header[56..88].copy_from_slice(&self.input_hash.0);
            w.write_all(&header)?;
            w.write_all(&json)?;
            let mut pos = HEADER_LEN + json.len() as u64;
            let mut crc = crc32fast::Hasher::new();
            let zeros = [0u8; ALIGN as usize];
            for ((_, _, data), info) in self.sections.iter().zip(&meta.sections) {
                // Padding before the first section lies outside the CRC'd data region; padding
                // between sections (always under 256 bytes) lies inside it.
                if pos < data_offset {
                    write_zeros(w, data_offset - pos)?;
                    pos = data_offset;
                }
                let pad = (info.offset - pos) as usize;
                crc.update(&zeros[..pad]);
                w.write_all(&zeros[..pad])?;
                data.write_le(w, &mut crc)?;
                pos = info.offset + info.bytes;
            }
            if pos < data_offset {
                write_zeros(w, data_offset - pos)?;
            }
            let crc = crc.finalize();
            use std::io::{Seek, SeekFrom};
            w.flush()?;
            let f = w.get_mut();
            f.seek(SeekFrom::Start(88))?;
            f.write_all(&crc.to_le_bytes())?;
            f.seek(SeekFrom::End(0))?;
            Ok(())
        });
        res.map_err(|e| FormatError::new(path, FormatErrorKind::Io(e)))
    }
}

/// A mapped, checked artifact.
pub struct Artifact {
    path: PathBuf,
    map: memmap2::Mmap,
    meta: Meta,
    input_hash: InputHash,
    crc: u32,
    data_offset: u64,
}

impl std::fmt::Debug for Artifact {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Artifact").field("path", &self.path).field("meta", &self.meta).finish()
    }
}

/// Whether the typed readers check the data CRC when they open an artifact (default on).
static VERIFY_ON_OPEN: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(true);

/// Turns the CRC check on opening off (`--no-verify`: for a huge file the user trusts) or on.
pub fn set_verify_on_open(on: bool) {
    VERIFY_ON_OPEN.store(on, std::sync::atomic::Ordering::Relaxed);
}

/// Whether the typed readers check the data CRC when they open an artifact.
pub fn verify_on_open() -> bool {
    VERIFY_ON_OPEN.load(std::sync::atomic::Ordering::Relaxed)
}

impl Artifact {
    /// [`Artifact::open`], then [`Artifact::verify`] unless [`set_verify_on_open`] turned it off:
    /// what every consumer uses, so that a flipped bit or a truncated copy is refused naming the
    /// stage to rerun instead of being computed with.
    ///
    /// A file whose data fails the check is moved aside to `<file>.corrupt` (nothing is lost, and
    /// Make, which judges by file times, then remakes it instead of taking it as current).
    pub fn open_verified(path: &Path, expect: Option<Kind>) -> Result<Artifact, FormatError> {
        let a = Artifact::open(path, expect)?;
        if verify_on_open() {
            if let Err(e) = a.verify() {
                let kind = a.meta.kind;
                drop(a);
                let mut aside = path.as_os_str().to_owned();
                aside.push(".corrupt");
                let aside = std::path::PathBuf::from(aside);
                let moved = match std::fs::rename(path, &aside) {
                    Ok(()) => format!("moved aside to {}", aside.display()),
                    Err(err) => format!("could not be moved aside ({err}): delete it"),
                };
                return Err(FormatError::new(path, FormatErrorKind::Corrupt { kind, detail: format!("{}; the file {moved}", e.kind) }));
            }
        }
        Ok(a)
    }

    /// Opens and checks `path`: magic, kind, version, byte order, length, metadata and section
    /// bounds. `expect` is the kind the caller needs (`None` accepts any kind, for inspection).
    /// Cheap: the data is mapped, not read; [`Artifact::verify`] checks the CRC.
    pub fn open(path: &Path, expect: Option<Kind>) -> Result<Artifact, FormatError> {
        let err = |k| FormatError::new(path, k);
        let file = std::fs::File::open(path).map_err(|e| err(FormatErrorKind::Io(e)))?;
        let actual = file.metadata().map_err(|e| err(FormatErrorKind::Io(e)))?.len();
        // Safety: zonal's artifacts are replaced by rename, never modified in place, so the mapped
        // file does not change while mapped unless a user edits it by hand while a stage runs.
        let map = unsafe { memmap2::Mmap::map(&file) }.map_err(|e| err(FormatErrorKind::Io(e)))?;
        let bad_magic = FormatErrorKind::BadMagic { expected: expect };
        if map.len() < 16 || &map[0..8] != MAGIC {
            return Err(err(bad_magic));
        }
        let kind = match Kind::from_tag(&map[8..16]) {
            Some(k) => k,
            None => {
                let found = String::from_utf8_lossy(&map[8..16]).trim_end_matches('\0').to_string();
                return Err(err(FormatErrorKind::WrongKind { expected: expect, found }));
            }
        };
        if let Some(e) = expect {
            if e != kind {
                return Err(err(FormatErrorKind::WrongKind { expected: Some(e), found: kind.name().into() }));
            }
        }
        if (map.len() as u64) < HEADER_LEN {
            return Err(err(FormatErrorKind::Truncated { kind, expected: HEADER_LEN, actual }));
        }
        let u32_at = |o: usize| u32::from_le_bytes(map[o..o + 4].try_into().unwrap());
        let u64_at = |o: usize| u64::from_le_bytes(map[o..o + 8].try_into().unwrap());
        let version = u32_at(16);
        if version != kind.version() {
            return Err(err(FormatErrorKind::WrongVersion { kind, found: version, supported: kind.version() }));
        }
        let bom = u32_at(20);
        if bom != BOM {
            return Err(err(FormatErrorKind::ByteOrder(bom)));
        }
        let file_len = u64_at(48);
        if file_len != actual {
            return Err(err(FormatErrorKind::Truncated { kind, expected: file_len, actual }));
        }
        let corrupt = |d: String| err(FormatErrorKind::Corrupt { kind, detail: d });
        let meta_off = u64_at(24);
        let meta_len = u64_at(32);
        let data_offset = u64_at(40);
        if meta_off != HEADER_LEN || meta_off.checked_add(meta_len).is_none_or(|e| e > data_offset) || data_offset > file_len || data_offset % ALIGN != 0 {
            return Err(corrupt(format!("header offsets meta {meta_off}+{meta_len}, data {data_offset}, length {file_len} are inconsistent")));
        }
        let meta: Meta = serde_json::from_slice(&map[meta_off as usize..(meta_off + meta_len) as usize])
            .map_err(|e| corrupt(format!("metadata JSON: {e}")))?;
        if meta.kind != kind || meta.version != version {
            return Err(corrupt("metadata kind/version disagree with the header".into()));
        }
        let input_hash = InputHash(map[56..88].try_into().unwrap());
        if meta.input_hash != input_hash.hex() {
            return Err(corrupt("metadata input_hash disagrees with the header".into()));
        }
        for s in &meta.sections {
            // Checked: a shape whose product wraps would pass for a small section.
            let n = s.shape.iter().try_fold(1u64, |a, &d| a.checked_mul(d)).and_then(|n| n.checked_mul(s.dtype.size() as u64));
            if s.offset % ALIGN != 0 || s.offset < data_offset || s.offset.checked_add(s.bytes).is_none_or(|e| e > file_len) || n != Some(s.bytes) {
                return Err(corrupt(format!("section {} (offset {}, {} bytes, shape {:?}) is out of bounds or inconsistent", s.name, s.offset, s.bytes, s.shape)));
            }
        }
        let crc = u32_at(88);
        Ok(Artifact { path: path.to_path_buf(), map, meta, input_hash, crc, data_offset })
    }

    /// Opens `path` as `kind` and refuses it unless it was made from inputs hashing to `expected`.
    pub fn open_current(path: &Path, kind: Kind, expected: &InputHash) -> Result<Artifact, FormatError> {
        let a = Artifact::open(path, Some(kind))?;
        a.check_hash(expected)?;
        Ok(a)
    }

    /// Refuses the artifact unless its input hash is `expected`.
    pub fn check_hash(&self, expected: &InputHash) -> Result<(), FormatError> {
        if &self.input_hash != expected {
            return Err(FormatError::new(&self.path, FormatErrorKind::Stale { kind: self.meta.kind, found: self.input_hash.to_string(), expected: expected.to_string() }));
        }
        Ok(())
    }

    /// Reads the whole data region and checks its CRC.
    pub fn verify(&self) -> Result<(), FormatError> {
        let found = crc32fast::hash(&self.map[self.data_offset as usize..]);
        if found != self.crc {
            return Err(FormatError::new(&self.path, FormatErrorKind::Checksum { kind: self.meta.kind, expected: self.crc, found }));
        }
        Ok(())
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }
    /// The metadata.
    pub fn meta(&self) -> &Meta {
        &self.meta
    }
    /// The input hash.
    pub fn input_hash(&self) -> InputHash {
        self.input_hash
    }
    /// The header's data CRC.
    pub fn crc(&self) -> u32 {
        self.crc
    }

    fn corrupt(&self, detail: String) -> FormatError {
        FormatError::new(&self.path, FormatErrorKind::Corrupt { kind: self.meta.kind, detail })
    }

    /// The metadata of section `name`.
    pub fn section_info(&self, name: &str) -> Result<&SectionInfo, FormatError> {
        self.meta.sections.iter().find(|s| s.name == name).ok_or_else(|| self.corrupt(format!("section {name} is missing")))
    }

    fn typed<T: Copy>(&self, name: &str, dtype: Dtype, shape: Option<&[u64]>) -> Result<&[T], FormatError> {
        let s = self.section_info(name)?;
        if s.dtype != dtype {
            return Err(self.corrupt(format!("section {name} is {:?}, expected {:?}", s.dtype, dtype)));
        }
        if let Some(want) = shape {
            if s.shape != want {
                return Err(self.corrupt(format!("section {name} has shape {:?}, expected {:?}", s.shape, want)));
            }
        }
        let bytes = &self.map[s.offset as usize..(s.offset + s.bytes) as usize];
        assert_eq!(bytes.as_ptr() as usize % std::mem::align_of::<T>(), 0);
        // Safety: the section lies inside the mapping (checked in `open`), starts at a multiple
        // of 256 bytes of a page-aligned mapping, so it is aligned for T; its length is a multiple
        // of size_of::<T>() (checked in `open`); every bit pattern is a valid f32/f64/u32/u8;
        // and the host is little-endian like the file.
        Ok(unsafe { std::slice::from_raw_parts(bytes.as_ptr() as *const T, bytes.len() / std::mem::size_of::<T>()) })
    }

    /// Section `name` as f64, checking its shape when `shape` is given.
    pub fn f64s(&self, name: &str, shape: Option<&[u64]>) -> Result<&[f64], FormatError> {
        self.typed(name, Dtype::F64, shape)
    }
    /// Section `name` as f32.
    pub fn f32s(&self, name: &str, shape: Option<&[u64]>) -> Result<&[f32], FormatError> {
        self.typed(name, Dtype::F32, shape)
    }
    /// Section `name` as u32.
    pub fn u32s(&self, name: &str, shape: Option<&[u64]>) -> Result<&[u32], FormatError> {
        self.typed(name, Dtype::U32, shape)
    }
    /// Section `name` as bytes.
    pub fn u8s(&self, name: &str, shape: Option<&[u64]>) -> Result<&[u8], FormatError> {
        self.typed(name, Dtype::U8, shape)
    }
    /// A field of the kind-specific metadata, deserialised.
    pub fn info_field<T: serde::de::DeserializeOwned>(&self, field: &str) -> Result<T, FormatError> {
        let v = self.meta.info.get(field).ok_or_else(|| self.corrupt(format!("metadata info.{field} is missing")))?;
        serde_json::from_value(v.clone()).map_err(|e| self.corrupt(format!("metadata info.{field}: {e}")))
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::hash::Hasher;

    pub(crate) fn sample(path: &Path, hash: InputHash) {
        let a = [1.0f64, 2.0, 3.0];
        let b = [0.5f32; 7];
        let c = [7u32, 8];
        let mut w = ArtifactWriter::new(Kind::Solution, "test 0", hash, &["R".into()]);
        w.info(serde_json::json!({"answer": 42}));
        w.section("a", &[3], Data::F64(&a)).section("b", &[7], Data::F32(&b)).section("c", &[2, 1], Data::U32(&c));
        w.write(path).unwrap();
    }

    #[test]
    fn round_trip_alignment_and_crc() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.bin");
        let h = Hasher::new("t").finish();
        sample(&p, h);
        let a = Artifact::open_current(&p, Kind::Solution, &h).unwrap();
        assert_eq!(a.f64s("a", Some(&[3])).unwrap(), &[1.0, 2.0, 3.0]);
        assert_eq!(a.f32s("b", None).unwrap(), &[0.5f32; 7]);
        assert_eq!(a.u32s("c", Some(&[2, 1])).unwrap(), &[7, 8]);
        assert_eq!(a.info_field::<u32>("answer").unwrap(), 42);
        for s in &a.meta().sections {
            assert_eq!(s.offset % 256, 0);
        }
        a.verify().unwrap();
        assert!(a.f64s("b", None).is_err());
        assert!(a.f64s("missing", None).unwrap_err().to_string().contains("section missing is missing"));
    }
}
