//! File I/O: PLY (ASCII, binary little/big endian), PCD (ASCII, binary), XYZ text,
//! and meshes as PLY, OBJ and STL.
//!
//! PLY vertex data can be streamed with [`PlyReader`] (one vertex at a time, constant
//! memory). Errors from malformed files name the line (text) or byte offset (binary).

use crate::error::{PcError, Result};
use crate::types::{Mesh, PointCloud};
use nalgebra::{Point3, Vector3};
use std::collections::HashMap;
use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Read, Write};
use std::path::Path;

/// Encoding of a PLY or PCD file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    /// Human-readable text.
    Ascii,
    /// Binary little-endian.
    Binary,
}

// ---------------------------------------------------------------- PLY

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "char" | "int8" => Self::I8,
            "uchar" | "uint8" => Self::U8,
            "short" | "int16" => Self::I16,
            "ushort" | "uint16" => Self::U16,
            "int" | "int32" => Self::I32,
            "uint" | "uint32" => Self::U32,
            "float" | "float32" => Self::F32,
            "double" | "float64" => Self::F64,
            _ => return None,
        })
    }
    fn size(self) -> usize {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::F64 => 8,
        }
    }
    fn decode(self, b: &[u8], big: bool) -> f64 {
        macro_rules! rd {
            ($t:ty, $n:expr) => {{
                let mut a = [0u8; $n];
                a.copy_from_slice(&b[..$n]);
                if big {
                    <$t>::from_be_bytes(a) as f64
                } else {
                    <$t>::from_le_bytes(a) as f64
                }
            }};
        }
        match self {
            Self::I8 => b[0] as i8 as f64,
            Self::U8 => b[0] as f64,
            Self::I16 => rd!(i16, 2),
            Self::U16 => rd!(u16, 2),
            Self::I32 => rd!(i32, 4),
            Self::U32 => rd!(u32, 4),
            Self::F32 => rd!(f32, 4),
            Self::F64 => rd!(f64, 8),
        }
    }
}

#[derive(Debug, Clone)]
enum Prop {
    Scalar(String, Scalar),
    List(String, Scalar, Scalar),
}

#[derive(Debug, Clone)]
struct Element {
    name: String,
    count: usize,
    props: Vec<Prop>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum PlyFmt {
    Ascii,
    Le,
    Be,
}

/// One vertex read from a PLY file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlyVertex {
    /// Position.
    pub point: Point3<f64>,
    /// Normal, if the file has `nx ny nz`.
    pub normal: Option<Vector3<f64>>,
    /// Colour, if the file has `red green blue`.
    pub color: Option<[u8; 3]>,
}

/// Streaming PLY reader: parses the header, then yields vertices one by one
/// ([`Iterator`]), then optionally faces ([`PlyReader::read_faces`]).
pub struct PlyReader<R: BufRead> {
    r: R,
    fmt: PlyFmt,
    elements: Vec<Element>,
    /// index of the element currently being read
    cur: usize,
    /// records of `cur` already consumed
    done: usize,
    line: usize,
    byte: u64,
    buf: String,
    vals: Vec<f64>,
    lists: Vec<Vec<f64>>,
    vmap: [Option<usize>; 9],
    failed: bool,
}

impl PlyReader<BufReader<File>> {
    /// Opens a PLY file for streaming.
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        Self::new(BufReader::with_capacity(1 << 16, File::open(path)?))
    }
}

impl<R: BufRead> PlyReader<R> {
    /// Parses the header from `r`.
    pub fn new(mut r: R) -> Result<Self> {
        let mut line_no = 0usize;
        let mut byte = 0u64;
        let mut buf = String::new();
        let mut next_line = |r: &mut R, buf: &mut String| -> Result<String> {
            buf.clear();
            let n = r.read_line(buf)?;
            line_no += 1;
            byte += n as u64;
            if n == 0 {
                return Err(PcError::Parse(format!(
                    "PLY header: unexpected end of file at line {line_no}"
                )));
            }
            Ok(buf.trim_end_matches(['\n', '\r']).to_string())
        };
        let first = next_line(&mut r, &mut buf)?;
        if first.trim() != "ply" {
            return Err(PcError::Parse("PLY line 1: expected magic 'ply'".into()));
        }
        let mut fmt = None;
        let mut elements: Vec<Element> = Vec::new();
        let mut ln = 1usize;
        loop {
            let l = next_line(&mut r, &mut buf)?;
            ln += 1;
            let t: Vec<&str> = l.split_whitespace().collect();
            if t.is_empty() {
                continue;
            }
            match t[0] {
                "format" => {
                    fmt = Some(match t.get(1).copied() {
                        Some("ascii") => PlyFmt::Ascii,
                        Some("binary_little_endian") => PlyFmt::Le,
                        Some("binary_big_endian") => PlyFmt::Be,
                        other => {
                            return Err(PcError::Parse(format!(
                                "PLY line {ln}: unknown format {other:?}"
                            )));
                        }
                    })
                }
                "comment" | "obj_info" => {}
                "element" => {
                    if t.len() != 3 {
                        return Err(PcError::Parse(format!(
                            "PLY line {ln}: malformed element line '{l}'"
                        )));
                    }
                    let count = t[2].parse().map_err(|_| {
                        PcError::Parse(format!("PLY line {ln}: bad element count '{}'", t[2]))
                    })?;
                    elements.push(Element {
                        name: t[1].to_string(),
                        count,
                        props: vec![],
                    });
                }
                "property" => {
                    let el = elements.last_mut().ok_or_else(|| {
                        PcError::Parse(format!("PLY line {ln}: property before any element"))
                    })?;
                    let bad = || PcError::Parse(format!("PLY line {ln}: malformed property '{l}'"));
                    if t.get(1) == Some(&"list") {
                        if t.len() != 5 {
                            return Err(bad());
                        }
                        let c = Scalar::parse(t[2]).ok_or_else(bad)?;
                        let i = Scalar::parse(t[3]).ok_or_else(bad)?;
                        el.props.push(Prop::List(t[4].to_string(), c, i));
                    } else {
                        if t.len() != 3 {
                            return Err(bad());
                        }
                        let s = Scalar::parse(t[1]).ok_or_else(bad)?;
                        el.props.push(Prop::Scalar(t[2].to_string(), s));
                    }
                }
                "end_header" => break,
                other => {
                    return Err(PcError::Parse(format!(
                        "PLY line {ln}: unknown header keyword '{other}'"
                    )));
                }
            }
        }
        let fmt = fmt.ok_or_else(|| PcError::Parse("PLY header: missing 'format' line".into()))?;
        let mut me = Self {
            r,
            fmt,
            elements,
            cur: 0,
            done: 0,
            line: ln,
            byte,
            buf,
            vals: Vec::new(),
            lists: Vec::new(),
            vmap: [None; 9],
            failed: false,
        };
        if let Some(vi) = me.elements.iter().position(|e| e.name == "vertex") {
            let names = ["x", "y", "z", "nx", "ny", "nz", "red", "green", "blue"];
            for (k, n) in names.iter().enumerate() {
                me.vmap[k] = me.elements[vi]
                    .props
                    .iter()
                    .position(|p| matches!(p, Prop::Scalar(s, _) if s == n));
            }
            if me.vmap[..3].iter().any(|m| m.is_none()) {
                return Err(PcError::Parse(
                    "PLY header: vertex element lacks x, y or z".into(),
                ));
            }
        }
        Ok(me)
    }

    /// Number of vertices announced by the header (0 if there is no vertex element).
    pub fn vertex_count(&self) -> usize {
        self.elements
            .iter()
            .find(|e| e.name == "vertex")
            .map_or(0, |e| e.count)
    }

    /// True when the file's vertices carry normals.
    pub fn has_normals(&self) -> bool {
        self.vmap[3..6].iter().all(|m| m.is_some())
    }

    /// True when the file's vertices carry colours.
    pub fn has_colors(&self) -> bool {
        self.vmap[6..9].iter().all(|m| m.is_some())
    }

    fn where_(&self) -> String {
        match self.fmt {
            PlyFmt::Ascii => format!("line {}", self.line + 1),
            _ => format!("byte {}", self.byte),
        }
    }

    /// Reads one record of element `ei` into self.vals / self.lists.
    fn read_record(&mut self, ei: usize) -> Result<()> {
        self.vals.clear();
        let nprops = self.elements[ei].props.len();
        if self.lists.len() < nprops {
            self.lists.resize(nprops, Vec::new());
        }
        match self.fmt {
            PlyFmt::Ascii => {
                self.buf.clear();
                let n = self.r.read_line(&mut self.buf)?;
                self.line += 1;
                if n == 0 {
                    return Err(PcError::Parse(format!(
                        "PLY line {}: unexpected end of file in element '{}'",
                        self.line, self.elements[ei].name
                    )));
                }
                let line = self.line;
                let mut tok = self.buf.split_whitespace();
                let mut next = |what: &str| -> Result<f64> {
                    let t = tok.next().ok_or_else(|| {
                        PcError::Parse(format!("PLY line {line}: missing value for '{what}'"))
                    })?;
                    t.parse::<f64>().map_err(|_| {
                        PcError::Parse(format!("PLY line {line}: cannot parse '{t}' for '{what}'"))
                    })
                };
                for (pi, p) in self.elements[ei].props.iter().enumerate() {
                    match p {
                        Prop::Scalar(name, _) => self.vals.push(next(name)?),
                        Prop::List(name, _, _) => {
                            let c = next(name)?;
                            if !(0.0..=1e6).contains(&c) || c.fract() != 0.0 {
                                return Err(PcError::Parse(format!(
                                    "PLY line {line}: bad list count {c}"
                                )));
                            }
                            let l = &mut self.lists[pi];
                            l.clear();
                            for _ in 0..c as usize {
                                l.push(next(name)?);
                            }
                            self.vals.push(f64::NAN);
                        }
                    }
                }
            }
            PlyFmt::Le | PlyFmt::Be => {
                let big = self.fmt == PlyFmt::Be;
                let mut b = [0u8; 8];
                for pi in 0..nprops {
                    let p = self.elements[ei].props[pi].clone();
                    match p {
                        Prop::Scalar(_, s) => {
                            self.read_exact(&mut b[..s.size()], ei)?;
                            self.vals.push(s.decode(&b, big));
                        }
                        Prop::List(_, c, i) => {
                            self.read_exact(&mut b[..c.size()], ei)?;
                            let n = c.decode(&b, big);
                            if !(0.0..=1e6).contains(&n) {
                                return Err(PcError::Parse(format!(
                                    "PLY byte {}: bad list count {n}",
                                    self.byte
                                )));
                            }
                            let mut l = std::mem::take(&mut self.lists[pi]);
                            l.clear();
                            for _ in 0..n as usize {
                                self.read_exact(&mut b[..i.size()], ei)?;
                                l.push(i.decode(&b, big));
                            }
                            self.lists[pi] = l;
                            self.vals.push(f64::NAN);
                        }
                    }
                }
            }
        }
        Ok(())
    }

    fn read_exact(&mut self, b: &mut [u8], ei: usize) -> Result<()> {
        self.r.read_exact(b).map_err(|e| {
            PcError::Parse(format!(
                "PLY byte {}: truncated data in element '{}' ({e})",
                self.byte, self.elements[ei].name
            ))
        })?;
        self.byte += b.len() as u64;
        Ok(())
    }

    /// Skips whole elements until `name` is current; returns false if absent / passed.
    fn seek_element(&mut self, name: &str) -> Result<bool> {
        while self.cur < self.elements.len() {
            if self.elements[self.cur].name == name {
                return Ok(true);
            }
            while self.done < self.elements[self.cur].count {
                self.read_record(self.cur)?;
                self.done += 1;
            }
            self.cur += 1;
            self.done = 0;
        }
        Ok(false)
    }

    fn next_vertex(&mut self) -> Result<Option<PlyVertex>> {
        if !self.seek_element("vertex")? {
            return Ok(None);
        }
        if self.done >= self.elements[self.cur].count {
            self.cur += 1;
            self.done = 0;
            return Ok(None);
        }
        let at = self.where_();
        self.read_record(self.cur)?;
        self.done += 1;
        let v = |k: usize| self.vmap[k].map(|i| self.vals[i]);
        let point = Point3::new(
            v(0).unwrap_or(0.0),
            v(1).unwrap_or(0.0),
            v(2).unwrap_or(0.0),
        );
        if !point.coords.iter().all(|c| c.is_finite()) {
            return Err(PcError::NonFinite(format!(
                "PLY {at}: vertex {} is {point:?}",
                self.done - 1
            )));
        }
        let normal = match (v(3), v(4), v(5)) {
            (Some(a), Some(b), Some(c)) => Some(Vector3::new(a, b, c)),
            _ => None,
        };
        let color = match (v(6), v(7), v(8)) {
            (Some(a), Some(b), Some(c)) => Some([a as u8, b as u8, c as u8]),
            _ => None,
        };
        Ok(Some(PlyVertex {
            point,
            normal,
            color,
        }))
    }

    /// After all vertices were consumed, reads the `face` element as triangles
    /// (polygons are fan-triangulated). Indices are checked against `n_vertices`.
    pub fn read_faces(&mut self, n_vertices: usize) -> Result<Vec<[u32; 3]>> {
        // drain remaining vertices if any
        while self.cur < self.elements.len() && self.elements[self.cur].name == "vertex" {
            if self.next_vertex()?.is_none() {
                break;
            }
        }
        let mut tris = Vec::new();
        if !self.seek_element("face")? {
            return Ok(tris);
        }
        let li = self.elements[self.cur]
            .props
            .iter()
            .position(|p| matches!(p, Prop::List(n, _, _) if n == "vertex_indices" || n == "vertex_index"))
            .ok_or_else(|| PcError::Parse("PLY header: face element has no vertex_indices list".into()))?;
        let count = self.elements[self.cur].count;
        tris.reserve(count);
        for f in 0..count {
            let at = self.where_();
            self.read_record(self.cur)?;
            let l = &self.lists[li];
            if l.len() < 3 {
                return Err(PcError::Parse(format!(
                    "PLY {at}: face {f} has {} vertices",
                    l.len()
                )));
            }
            for &v in l.iter() {
                if v < 0.0 || v as usize >= n_vertices {
                    return Err(PcError::Parse(format!(
                        "PLY {at}: face {f} index {v} out of range"
                    )));
                }
            }
            for k in 1..l.len() - 1 {
                tris.push([l[0] as u32, l[k] as u32, l[k + 1] as u32]);
            }
        }
        self.cur += 1;
        self.done = 0;
        Ok(tris)
    }
}

impl<R: BufRead> Iterator for PlyReader<R> {
    type Item = Result<PlyVertex>;
    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        match self.next_vertex() {
            Ok(Some(v)) => Some(Ok(v)),
            Ok(None) => None,
            Err(e) => {
                self.failed = true;
                Some(Err(e))
            }
        }
    }
}

fn collect_vertices<R: BufRead>(rd: &mut PlyReader<R>) -> Result<PointCloud> {
    let n = rd.vertex_count();
    let (hn, hc) = (rd.has_normals(), rd.has_colors());
    let mut pts = Vec::with_capacity(n);
    let mut nor = if hn {
        Some(Vec::with_capacity(n))
    } else {
        None
    };
    let mut col = if hc {
        Some(Vec::with_capacity(n))
    } else {
        None
    };
    for v in rd.by_ref() {
        let v = v?;
        pts.push(v.point);
        if let (Some(nv), Some(x)) = (nor.as_mut(), v.normal) {
            nv.push(x);
        }
        if let (Some(cv), Some(x)) = (col.as_mut(), v.color) {
            cv.push(x);
        }
    }
    Ok(PointCloud {
        points: pts,
        normals: nor,
        colors: col,
    })
}

/// Reads a PLY point cloud from any buffered reader.
pub fn read_ply_from<R: BufRead>(r: R) -> Result<PointCloud> {
    let mut rd = PlyReader::new(r)?;
    collect_vertices(&mut rd)
}

/// Reads a PLY mesh (vertices + faces) from any buffered reader.
pub fn read_ply_mesh_from<R: BufRead>(r: R) -> Result<Mesh> {
    let mut rd = PlyReader::new(r)?;
    let c = collect_vertices(&mut rd)?;
    let tris = rd.read_faces(c.points.len())?;
    Ok(Mesh {
        vertices: c.points,
        triangles: tris,
    })
}

fn ply_header(
    w: &mut impl Write,
    enc: Encoding,
    n: usize,
    normals: bool,
    colors: bool,
    faces: Option<usize>,
) -> Result<()> {
    writeln!(w, "ply")?;
    writeln!(
        w,
        "format {} 1.0",
        if enc == Encoding::Ascii {
            "ascii"
        } else {
            "binary_little_endian"
        }
    )?;
    writeln!(w, "comment written by pcseg")?;
    writeln!(w, "element vertex {n}")?;
    let t = if faces.is_some() { "float" } else { "double" };
    for a in ["x", "y", "z"] {
        writeln!(w, "property {t} {a}")?;
    }
    if normals {
        for a in ["nx", "ny", "nz"] {
            writeln!(w, "property double {a}")?;
        }
    }
    if colors {
        for a in ["red", "green", "blue"] {
            writeln!(w, "property uchar {a}")?;
        }
    }
    if let Some(f) = faces {
        writeln!(w, "element face {f}")?;
        writeln!(w, "property list uchar int vertex_indices")?;
    }
    writeln!(w, "end_header")?;
    Ok(())
}

/// Writes a point cloud (with its normals/colours if present) as PLY.
/// Positions and normals are written as `double`, so binary round trips are exact.
pub fn write_ply_to(w: &mut impl Write, c: &PointCloud, enc: Encoding) -> Result<()> {
    ply_header(
        w,
        enc,
        c.points.len(),
        c.normals.is_some(),
        c.colors.is_some(),
        None,
    )?;
    for i in 0..c.points.len() {
        let p = c.points[i];
        match enc {
            Encoding::Ascii => {
                write!(w, "{} {} {}", p.x, p.y, p.z)?;
                if let Some(n) = &c.normals {
                    write!(w, " {} {} {}", n[i].x, n[i].y, n[i].z)?;
                }
                if let Some(col) = &c.colors {
                    write!(w, " {} {} {}", col[i][0], col[i][1], col[i][2])?;
                }
                writeln!(w)?;
            }
            Encoding::Binary => {
                for v in [p.x, p.y, p.z] {
                    w.write_all(&v.to_le_bytes())?;
                }
                if let Some(n) = &c.normals {
                    for v in [n[i].x, n[i].y, n[i].z] {
                        w.write_all(&v.to_le_bytes())?;
                    }
                }
                if let Some(col) = &c.colors {
                    w.write_all(&col[i])?;
                }
            }
        }
    }
    w.flush()?;
    Ok(())
}

/// Writes a mesh as PLY (float vertices, `list uchar int vertex_indices` faces — the
/// workspace's fixture format when `enc` is binary).
pub fn write_ply_mesh_to(w: &mut impl Write, m: &Mesh, enc: Encoding) -> Result<()> {
    ply_header(
        w,
        enc,
        m.vertices.len(),
        false,
        false,
        Some(m.triangles.len()),
    )?;
    for p in &m.vertices {
        match enc {
            Encoding::Ascii => writeln!(w, "{} {} {}", p.x as f32, p.y as f32, p.z as f32)?,
            Encoding::Binary => {
                for v in [p.x, p.y, p.z] {
                    w.write_all(&(v as f32).to_le_bytes())?;
                }
            }
        }
    }
    for t in &m.triangles {
        match enc {
            Encoding::Ascii => writeln!(w, "3 {} {} {}", t[0], t[1], t[2])?,
            Encoding::Binary => {
                w.write_all(&[3u8])?;
                for &v in t {
                    w.write_all(&(v as i32).to_le_bytes())?;
                }
            }
        }
    }
    w.flush()?;
    Ok(())
}

// ---------------------------------------------------------------- PCD

/// Reads a PCD file (`DATA ascii` or `DATA binary`; fields x y z, optional
/// normal_x/normal_y/normal_z and packed rgb/rgba).
pub fn read_pcd_from<R: BufRead>(mut r: R) -> Result<PointCloud> {
    let mut fields: Vec<String> = vec![];
    let mut sizes: Vec<usize> = vec![];
    let mut types: Vec<char> = vec![];
    let mut counts: Vec<usize> = vec![];
    let mut npoints: Option<usize> = None;
    let mut data = None;
    let mut ln = 0usize;
    let mut byte = 0u64;
    let mut buf = String::new();
    while data.is_none() {
        buf.clear();
        let n = r.read_line(&mut buf)?;
        ln += 1;
        byte += n as u64;
        if n == 0 {
            return Err(PcError::Parse(format!(
                "PCD line {ln}: end of file before DATA"
            )));
        }
        let l = buf.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let t: Vec<&str> = l.split_whitespace().collect();
        let bad = |what: &str| PcError::Parse(format!("PCD line {ln}: bad {what}"));
        match t[0] {
            "VERSION" | "WIDTH" | "HEIGHT" | "VIEWPOINT" => {}
            "FIELDS" => fields = t[1..].iter().map(|s| s.to_string()).collect(),
            "SIZE" => {
                sizes = t[1..]
                    .iter()
                    .map(|s| s.parse().map_err(|_| bad("SIZE")))
                    .collect::<Result<_>>()?
            }
            "TYPE" => {
                types = t[1..]
                    .iter()
                    .map(|s| s.chars().next().unwrap_or('?'))
                    .collect()
            }
            "COUNT" => {
                counts = t[1..]
                    .iter()
                    .map(|s| s.parse().map_err(|_| bad("COUNT")))
                    .collect::<Result<_>>()?
            }
            "POINTS" => {
                npoints = Some(
                    t.get(1)
                        .and_then(|s| s.parse().ok())
                        .ok_or_else(|| bad("POINTS"))?,
                )
            }
            "DATA" => {
                data = Some(match t.get(1).copied() {
                    Some("ascii") => Encoding::Ascii,
                    Some("binary") => Encoding::Binary,
                    other => {
                        return Err(PcError::Parse(format!(
                            "PCD line {ln}: unsupported DATA {other:?}"
                        )));
                    }
                })
            }
            other => {
                return Err(PcError::Parse(format!(
                    "PCD line {ln}: unknown header keyword '{other}'"
                )));
            }
        }
    }
    if counts.is_empty() {
        counts = vec![1; fields.len()];
    }
    if sizes.len() != fields.len() || types.len() != fields.len() || counts.len() != fields.len() {
        return Err(PcError::Parse(
            "PCD header: FIELDS/SIZE/TYPE/COUNT lengths differ".into(),
        ));
    }
    let n = npoints.ok_or_else(|| PcError::Parse("PCD header: missing POINTS".into()))?;
    // column offsets of each field (in values)
    let mut col = Vec::new();
    let mut c = 0;
    for k in &counts {
        col.push(c);
        c += k;
    }
    let ncols = c;
    let find = |name: &str| fields.iter().position(|f| f == name);
    let (fx, fy, fz) = match (find("x"), find("y"), find("z")) {
        (Some(a), Some(b), Some(c)) => (a, b, c),
        _ => return Err(PcError::Parse("PCD header: fields x y z missing".into())),
    };
    let fn_ = match (find("normal_x"), find("normal_y"), find("normal_z")) {
        (Some(a), Some(b), Some(c)) => Some((a, b, c)),
        _ => None,
    };
    let frgb = find("rgb").or_else(|| find("rgba"));
    let mut pts = Vec::with_capacity(n);
    let mut nor = fn_.map(|_| Vec::with_capacity(n));
    let mut cols = frgb.map(|_| Vec::with_capacity(n));
    let mut vals = vec![0f64; ncols];
    let mut raw_rgb = 0u32;
    let mut rec = Vec::new();
    for i in 0..n {
        match data {
            Some(Encoding::Ascii) => {
                buf.clear();
                let m = r.read_line(&mut buf)?;
                ln += 1;
                if m == 0 {
                    return Err(PcError::Parse(format!(
                        "PCD line {ln}: file ends after {i} of {n} points"
                    )));
                }
                let toks: Vec<&str> = buf.split_whitespace().collect();
                if toks.len() < ncols {
                    return Err(PcError::Parse(format!(
                        "PCD line {ln}: {} values, expected {ncols}",
                        toks.len()
                    )));
                }
                for (k, t) in toks.iter().take(ncols).enumerate() {
                    vals[k] = t.parse::<f64>().map_err(|_| {
                        PcError::Parse(format!("PCD line {ln}: cannot parse '{t}'"))
                    })?;
                }
                if let Some(f) = frgb {
                    let t = toks[col[f]];
                    raw_rgb = t
                        .parse::<f32>()
                        .map(|v| v.to_bits())
                        .or_else(|_| t.parse::<u32>())
                        .unwrap_or(0);
                }
            }
            _ => {
                let recsize: usize = sizes.iter().zip(&counts).map(|(s, c)| s * c).sum();
                rec.resize(recsize, 0u8);
                r.read_exact(&mut rec).map_err(|_| {
                    PcError::Parse(format!(
                        "PCD byte {byte}: truncated after {i} of {n} points"
                    ))
                })?;
                byte += recsize as u64;
                let mut off = 0;
                for f in 0..fields.len() {
                    for k in 0..counts[f] {
                        let b = &rec[off..off + sizes[f]];
                        let s = match (types[f], sizes[f]) {
                            ('F', 4) => Scalar::F32,
                            ('F', 8) => Scalar::F64,
                            ('U', 1) => Scalar::U8,
                            ('U', 2) => Scalar::U16,
                            ('U', 4) => Scalar::U32,
                            ('I', 1) => Scalar::I8,
                            ('I', 2) => Scalar::I16,
                            ('I', 4) => Scalar::I32,
                            (t, s) => {
                                return Err(PcError::Parse(format!(
                                    "PCD header: unsupported TYPE {t} SIZE {s}"
                                )));
                            }
                        };
                        vals[col[f] + k] = s.decode(b, false);
                        if Some(f) == frgb && k == 0 && sizes[f] == 4 {
                            raw_rgb = u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
                        }
                        off += sizes[f];
                    }
                }
            }
        }
        let p = Point3::new(vals[col[fx]], vals[col[fy]], vals[col[fz]]);
        if !p.coords.iter().all(|v| v.is_finite()) {
            return Err(PcError::NonFinite(format!("PCD point {i} is {p:?}")));
        }
        pts.push(p);
        if let (Some(nv), Some((a, b, c))) = (nor.as_mut(), fn_) {
            nv.push(Vector3::new(vals[col[a]], vals[col[b]], vals[col[c]]));
        }
        if let Some(cv) = cols.as_mut() {
            cv.push([(raw_rgb >> 16) as u8, (raw_rgb >> 8) as u8, raw_rgb as u8]);
        }
    }
    Ok(PointCloud {
        points: pts,
        normals: nor,
        colors: cols,
    })
}

/// Writes a PCD file (x y z as F8, normals as F8, colours as packed F4 `rgb`).
pub fn write_pcd_to(w: &mut impl Write, c: &PointCloud, enc: Encoding) -> Result<()> {
    let (mut f, mut s, mut t) = (vec!["x", "y", "z"], vec!["8"; 3], vec!["F"; 3]);
    if c.normals.is_some() {
        f.extend(["normal_x", "normal_y", "normal_z"]);
        s.extend(["8"; 3]);
        t.extend(["F"; 3]);
    }
    if c.colors.is_some() {
        f.push("rgb");
        s.push("4");
        t.push("F");
    }
    let n = c.points.len();
    writeln!(w, "# .PCD v0.7 - written by pcseg")?;
    writeln!(
        w,
        "VERSION 0.7\nFIELDS {}\nSIZE {}\nTYPE {}",
        f.join(" "),
        s.join(" "),
        t.join(" ")
    )?;
    writeln!(
        w,
        "COUNT {}\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}",
        vec!["1"; f.len()].join(" ")
    )?;
    writeln!(
        w,
        "DATA {}",
        if enc == Encoding::Ascii {
            "ascii"
        } else {
            "binary"
        }
    )?;
    for i in 0..n {
        let p = c.points[i];
        let mut v = vec![p.x, p.y, p.z];
        if let Some(nv) = &c.normals {
            v.extend([nv[i].x, nv[i].y, nv[i].z]);
        }
        let rgb = c.colors.as_ref().map(|cv| {
            let [r, g, b] = cv[i];
            ((r as u32) << 16) | ((g as u32) << 8) | b as u32
        });
        match enc {
            Encoding::Ascii => {
                let mut s: Vec<String> = v.iter().map(|x| x.to_string()).collect();
                if let Some(rgb) = rgb {
                    s.push(f32::from_bits(rgb).to_string());
                }
                writeln!(w, "{}", s.join(" "))?;
            }
            Encoding::Binary => {
                for x in v {
                    w.write_all(&x.to_le_bytes())?;
                }
                if let Some(rgb) = rgb {
                    w.write_all(&rgb.to_le_bytes())?;
                }
            }
        }
    }
    w.flush()?;
    Ok(())
}

// ---------------------------------------------------------------- XYZ

/// Reads whitespace- or comma-separated `x y z [nx ny nz]` lines (`#` comments).
pub fn read_xyz_from<R: BufRead>(r: R) -> Result<PointCloud> {
    let mut pts = Vec::new();
    let mut nor: Vec<Vector3<f64>> = Vec::new();
    let mut all_normals = true;
    for (li, line) in r.lines().enumerate() {
        let line = line?;
        let l = line.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let v: Vec<f64> = l
            .split(|c: char| c.is_whitespace() || c == ',')
            .filter(|s| !s.is_empty())
            .map(|s| {
                s.parse::<f64>()
                    .map_err(|_| PcError::Parse(format!("XYZ line {}: cannot parse '{s}'", li + 1)))
            })
            .collect::<Result<_>>()?;
        if v.len() < 3 {
            return Err(PcError::Parse(format!(
                "XYZ line {}: {} values, expected at least 3",
                li + 1,
                v.len()
            )));
        }
        if !v.iter().all(|x| x.is_finite()) {
            return Err(PcError::NonFinite(format!(
                "XYZ line {}: non-finite value",
                li + 1
            )));
        }
        pts.push(Point3::new(v[0], v[1], v[2]));
        if v.len() >= 6 {
            nor.push(Vector3::new(v[3], v[4], v[5]));
        } else {
            all_normals = false;
        }
    }
    let normals = (all_normals && !pts.is_empty()).then_some(nor);
    Ok(PointCloud {
        points: pts,
        normals,
        colors: None,
    })
}

/// Writes `x y z [nx ny nz]` lines.
pub fn write_xyz_to(w: &mut impl Write, c: &PointCloud) -> Result<()> {
    for (i, p) in c.points.iter().enumerate() {
        write!(w, "{} {} {}", p.x, p.y, p.z)?;
        if let Some(n) = &c.normals {
            write!(w, " {} {} {}", n[i].x, n[i].y, n[i].z)?;
        }
        writeln!(w)?;
    }
    w.flush()?;
    Ok(())
}

// ---------------------------------------------------------------- OBJ / STL

/// Reads the `v` and `f` records of a Wavefront OBJ (polygons fan-triangulated,
/// `a/b/c` and negative indices handled; other records ignored).
pub fn read_obj_from<R: BufRead>(r: R) -> Result<Mesh> {
    let mut m = Mesh::default();
    for (li, line) in r.lines().enumerate() {
        let line = line?;
        let mut t = line.split_whitespace();
        let bad = |s: &str| PcError::Parse(format!("OBJ line {}: {s}", li + 1));
        match t.next() {
            Some("v") => {
                let v: Vec<f64> = t
                    .take(3)
                    .map(|s| s.parse::<f64>().map_err(|_| bad("bad vertex")))
                    .collect::<Result<_>>()?;
                if v.len() != 3 || !v.iter().all(|x| x.is_finite()) {
                    return Err(bad("vertex needs 3 finite coordinates"));
                }
                m.vertices.push(Point3::new(v[0], v[1], v[2]));
            }
            Some("f") => {
                let nv = m.vertices.len() as i64;
                let idx: Vec<u32> = t
                    .map(|s| {
                        let i: i64 = s
                            .split('/')
                            .next()
                            .unwrap_or("")
                            .parse()
                            .map_err(|_| bad("bad face index"))?;
                        let j = if i < 0 { nv + i } else { i - 1 };
                        if j < 0 || j >= nv {
                            return Err(bad("face index out of range"));
                        }
                        Ok(j as u32)
                    })
                    .collect::<Result<_>>()?;
                if idx.len() < 3 {
                    return Err(bad("face with fewer than 3 vertices"));
                }
                for k in 1..idx.len() - 1 {
                    m.triangles.push([idx[0], idx[k], idx[k + 1]]);
                }
            }
            _ => {}
        }
    }
    Ok(m)
}

/// Writes a mesh as Wavefront OBJ.
pub fn write_obj_to(w: &mut impl Write, m: &Mesh) -> Result<()> {
    writeln!(w, "# written by pcseg")?;
    for p in &m.vertices {
        writeln!(w, "v {} {} {}", p.x, p.y, p.z)?;
    }
    for t in &m.triangles {
        writeln!(w, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1)?;
    }
    w.flush()?;
    Ok(())
}

/// Reads a binary or ASCII STL; coincident vertices are merged.
pub fn read_stl_from<R: Read>(mut r: R) -> Result<Mesh> {
    let mut data = Vec::new();
    r.read_to_end(&mut data)?;
    let mut tris: Vec<[Point3<f64>; 3]> = Vec::new();
    let is_binary = data.len() >= 84 && {
        let n = u32::from_le_bytes([data[80], data[81], data[82], data[83]]) as usize;
        84 + 50 * n == data.len()
    };
    if is_binary {
        let n = (data.len() - 84) / 50;
        for i in 0..n {
            let o = 84 + 50 * i + 12;
            let f = |k: usize| {
                f32::from_le_bytes([
                    data[o + 4 * k],
                    data[o + 4 * k + 1],
                    data[o + 4 * k + 2],
                    data[o + 4 * k + 3],
                ]) as f64
            };
            tris.push([
                Point3::new(f(0), f(1), f(2)),
                Point3::new(f(3), f(4), f(5)),
                Point3::new(f(6), f(7), f(8)),
            ]);
        }
    } else {
        let text = std::str::from_utf8(&data).map_err(|e| {
            PcError::Parse(format!(
                "STL byte {}: not binary STL and not UTF-8 text",
                e.valid_up_to()
            ))
        })?;
        if !text.trim_start().starts_with("solid") {
            return Err(PcError::Parse(
                "STL byte 0: neither a binary STL of consistent size nor ASCII 'solid'".into(),
            ));
        }
        let mut cur = Vec::new();
        for (li, line) in text.lines().enumerate() {
            let mut t = line.split_whitespace();
            if t.next() == Some("vertex") {
                let v: Vec<f64> = t
                    .map(|s| {
                        s.parse::<f64>()
                            .map_err(|_| PcError::Parse(format!("STL line {}: bad vertex", li + 1)))
                    })
                    .collect::<Result<_>>()?;
                if v.len() != 3 {
                    return Err(PcError::Parse(format!(
                        "STL line {}: vertex needs 3 values",
                        li + 1
                    )));
                }
                cur.push(Point3::new(v[0], v[1], v[2]));
                if cur.len() == 3 {
                    tris.push([cur[0], cur[1], cur[2]]);
                    cur.clear();
                }
            }
        }
    }
    let mut m = Mesh::default();
    let mut map: HashMap<[u64; 3], u32> = HashMap::new();
    for t in tris {
        let mut idx = [0u32; 3];
        for (k, p) in t.iter().enumerate() {
            if !p.coords.iter().all(|v| v.is_finite()) {
                return Err(PcError::NonFinite(format!(
                    "STL triangle {} has vertex {p:?}",
                    m.triangles.len()
                )));
            }
            let key = [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()];
            idx[k] = *map.entry(key).or_insert_with(|| {
                m.vertices.push(*p);
                (m.vertices.len() - 1) as u32
            });
        }
        m.triangles.push(idx);
    }
    Ok(m)
}

/// Writes a binary STL.
pub fn write_stl_to(w: &mut impl Write, m: &Mesh) -> Result<()> {
    let mut hdr = [0u8; 80];
    hdr[..16].copy_from_slice(b"pcseg binary STL");
    w.write_all(&hdr)?;
    w.write_all(&(m.triangles.len() as u32).to_le_bytes())?;
    for t in &m.triangles {
        let [a, b, c] = t.map(|i| m.vertices[i as usize]);
        let n = (b - a)
            .cross(&(c - a))
            .try_normalize(0.0)
            .unwrap_or_else(Vector3::zeros);
        for v in [n.x, n.y, n.z, a.x, a.y, a.z, b.x, b.y, b.z, c.x, c.y, c.z] {
            w.write_all(&(v as f32).to_le_bytes())?;
        }
        w.write_all(&[0u8, 0u8])?;
    }
    w.flush()?;
    Ok(())
}

// ---------------------------------------------------------------- by extension

fn ext(path: &Path) -> String {
    path.extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase()
}

/// Reads a point cloud, choosing the format by extension (`ply`, `pcd`, `xyz`/`txt`/`csv`).
/// Mesh formats (`obj`, `stl`) yield their vertices.
pub fn read_cloud(path: impl AsRef<Path>) -> Result<PointCloud> {
    let p = path.as_ref();
    let r = BufReader::with_capacity(1 << 16, File::open(p)?);
    match ext(p).as_str() {
        "ply" => read_ply_from(r),
        "pcd" => read_pcd_from(r),
        "xyz" | "txt" | "csv" | "pts" => read_xyz_from(r),
        "obj" => Ok(PointCloud::from_points(read_obj_from(r)?.vertices)),
        "stl" => Ok(PointCloud::from_points(read_stl_from(r)?.vertices)),
        e => Err(PcError::InvalidParam(format!(
            "unknown point-cloud extension '{e}' of {}",
            p.display()
        ))),
    }
}

/// Writes a point cloud, choosing the format by extension (`ply` and `pcd` binary, `xyz`).
pub fn write_cloud(path: impl AsRef<Path>, c: &PointCloud) -> Result<()> {
    let p = path.as_ref();
    let mut w = BufWriter::new(File::create(p)?);
    match ext(p).as_str() {
        "ply" => write_ply_to(&mut w, c, Encoding::Binary),
        "pcd" => write_pcd_to(&mut w, c, Encoding::Binary),
        "xyz" | "txt" => write_xyz_to(&mut w, c),
        e => Err(PcError::InvalidParam(format!(
            "unknown point-cloud extension '{e}' of {}",
            p.display()
        ))),
    }
}

/// Reads a mesh by extension (`ply`, `obj`, `stl`).
pub fn read_mesh(path: impl AsRef<Path>) -> Result<Mesh> {
    let p = path.as_ref();
    let f = File::open(p)?;
    match ext(p).as_str() {
        "ply" => read_ply_mesh_from(BufReader::new(f)),
        "obj" => read_obj_from(BufReader::new(f)),
        "stl" => read_stl_from(BufReader::new(f)),
        e => Err(PcError::InvalidParam(format!(
            "unknown mesh extension '{e}' of {}",
            p.display()
        ))),
    }
}

/// Writes a mesh by extension (`ply` binary, `obj`, `stl` binary).
pub fn write_mesh(path: impl AsRef<Path>, m: &Mesh) -> Result<()> {
    let p = path.as_ref();
    let mut w = BufWriter::new(File::create(p)?);
    match ext(p).as_str() {
        "ply" => write_ply_mesh_to(&mut w, m, Encoding::Binary),
        "obj" => write_obj_to(&mut w, m),
        "stl" => write_stl_to(&mut w, m),
        e => Err(PcError::InvalidParam(format!(
            "unknown mesh extension '{e}' of {}",
            p.display()
        ))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn malformed_ascii_ply_names_line() {
        let s = "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n1 x 3\n";
        let e = read_ply_from(s.as_bytes()).unwrap_err().to_string();
        assert!(e.contains("line 9"), "{e}");
    }

    #[test]
    fn truncated_binary_ply_names_byte() {
        let c = PointCloud::from_points(vec![Point3::new(1.0, 2.0, 3.0); 3]);
        let mut v = Vec::new();
        write_ply_to(&mut v, &c, Encoding::Binary).unwrap();
        v.truncate(v.len() - 5);
        let e = read_ply_from(&v[..]).unwrap_err().to_string();
        assert!(e.contains("byte"), "{e}");
    }

    #[test]
    fn mesh_ply_obj_stl_roundtrip() {
        let m = Mesh {
            vertices: vec![
                Point3::new(0.0, 0.0, 0.0),
                Point3::new(1.0, 0.0, 0.0),
                Point3::new(0.0, 1.0, 0.0),
                Point3::new(0.0, 0.0, 1.0),
            ],
            triangles: vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        };
        let mut v = Vec::new();
        write_ply_mesh_to(&mut v, &m, Encoding::Binary).unwrap();
        assert_eq!(read_ply_mesh_from(&v[..]).unwrap(), m);
        let mut v = Vec::new();
        write_ply_mesh_to(&mut v, &m, Encoding::Ascii).unwrap();
        assert_eq!(read_ply_mesh_from(&v[..]).unwrap(), m);
        let mut v = Vec::new();
        write_obj_to(&mut v, &m).unwrap();
        assert_eq!(read_obj_from(&v[..]).unwrap(), m);
        let mut v = Vec::new();
        write_stl_to(&mut v, &m).unwrap();
        let s = read_stl_from(&v[..]).unwrap();
        assert_eq!(s.vertices.len(), 4);
        let tri = |mm: &Mesh, t: usize| mm.triangles[t].map(|i| mm.vertices[i as usize]);
        for t in 0..4 {
            assert_eq!(tri(&s, t), tri(&m, t));
        }
    }

    #[test]
    fn ply_skips_unknown_elements_and_reads_quads() {
        let s = "ply\nformat ascii 1.0\nelement camera 1\nproperty float a\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_index\nend_header\n7\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n";
        let m = read_ply_mesh_from(s.as_bytes()).unwrap();
        assert_eq!(m.vertices.len(), 4);
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    }

    #[test]
    fn nan_in_xyz_is_error() {
        assert!(matches!(
            read_xyz_from("1 2 NaN\n".as_bytes()),
            Err(PcError::NonFinite(_))
        ));
    }
}
