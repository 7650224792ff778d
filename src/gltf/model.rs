//! The model an asset carries: metadata as JSON in `extras.orthoblend`, its large arrays (means,
//! bases, sigmas, eigenvalues, hierarchy bases, the reference shape) as exact little-endian f64 in
//! the binary buffer, so the JSON stays small and the numbers keep every bit.
//!
//! The arrays travel in one accessor named [`ACCESSOR_NAME`] (`SCALAR` unsigned 32-bit, two per
//! f64: glTF has no f64 accessors). An accessor, not a bare buffer view, because tools that
//! rebuild buffer views from accessors (glTF-Transform) keep accessors and their names. In the
//! JSON each packed array is `{"f64": [first, count]}` (in values), and `extras.orthoblend.data`
//! holds the accessor's name, byte length and an FNV-1a checksum: a tool that drops unreferenced
//! data (glTF-Transform's `prune`, gltfpack) leaves a reference that matches nothing, which reading
//! reports, asking for `--model ORIGINAL.glb`, instead of reading other data.

use serde_json::{json, Value};

use super::load::Source;
use crate::asset::{AssetModel, UncheckedModel, MODEL_VERSION};
use crate::error::{Error, Location, Problems, Result};

/// The name of the accessor that holds the model's arrays.
pub const ACCESSOR_NAME: &str = "orthoblend.model";

/// Arrays shorter than this stay in the JSON.
const MIN_PACKED: usize = 16;

/// The model as packed JSON and the bytes of its arrays.
pub(crate) struct Packed {
    /// `extras.orthoblend` without its `data` reference (see [`Packed::reference`]).
    pub json: Value,
    /// The f64 arrays, concatenated.
    pub bytes: Vec<u8>,
}

impl Packed {
    /// `extras.orthoblend` with its `data` reference to the accessor holding [`Packed::bytes`].
    pub fn extras(&self) -> Value {
        let mut j = self.json.clone();
        if !self.bytes.is_empty() {
            j["data"] = json!({
                "accessor": ACCESSOR_NAME, "byteLength": self.bytes.len(), "fnv1a": format!("{:016x}", fnv1a(&self.bytes)),
            });
        }
        j
    }

    /// The accessor JSON for the bytes in buffer view `view`.
    pub fn accessor(&self, view: usize) -> Value {
        json!({ "bufferView": view, "componentType": 5125, "type": "SCALAR", "count": self.bytes.len() / 4,
                "name": ACCESSOR_NAME })
    }
}

/// FNV-1a (64-bit) of `bytes`: a checksum that says whether bytes are the ones written.
pub(crate) fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3))
}

/// Packs `model`: every array of at least [`MIN_PACKED`] floats goes to the bytes.
pub(crate) fn pack(model: &AssetModel) -> Result<Packed> {
    let mut json =
        serde_json::to_value(model).map_err(|e| Error::Invalid(format!("cannot serialise the model: {e}")))?;
    let mut bytes = Vec::new();
    pack_value(&mut json, &mut bytes);
    Ok(Packed { json, bytes })
}

fn pack_value(v: &mut Value, bytes: &mut Vec<u8>) {
    match v {
        Value::Array(a) if a.len() >= MIN_PACKED && a.iter().all(Value::is_f64) => {
            let first = bytes.len() / 8;
            for x in a.iter() {
                bytes.extend_from_slice(&x.as_f64().unwrap_or(f64::NAN).to_le_bytes());
            }
            *v = json!({ "f64": [first, a.len()] });
        }
        Value::Array(a) => a.iter_mut().for_each(|x| pack_value(x, bytes)),
        Value::Object(o) => o.values_mut().for_each(|x| pack_value(x, bytes)),
        _ => {}
    }
}

fn unpack_value(v: &mut Value, values: &[f64]) -> std::result::Result<(), String> {
    match v {
        Value::Object(o) if o.len() == 1 && o.contains_key("f64") => {
            let range =
                o["f64"].as_array().filter(|r| r.len() == 2).and_then(|r| Some((r[0].as_u64()?, r[1].as_u64()?)));
            let (first, count) = range.ok_or("a packed array's reference is not [first, count]")?;
            let (first, count) = (first as usize, count as usize);
            let slice = first
                .checked_add(count)
                .and_then(|end| values.get(first..end))
                .ok_or_else(|| format!("a packed array [{first}, {count}] runs past the {} values", values.len()))?;
            *v = Value::Array(
                slice.iter().map(|&x| serde_json::Number::from_f64(x).map_or(Value::Null, Value::Number)).collect(),
            );
            Ok(())
        }
        Value::Array(a) => a.iter_mut().try_for_each(|x| unpack_value(x, values)),
        Value::Object(o) => o.values_mut().try_for_each(|x| unpack_value(x, values)),
        _ => Ok(()),
    }
}

/// What a file says of its model.
pub(crate) enum Carried {
    /// No `extras.orthoblend`.
    None,
    /// `extras.orthoblend` whose binary data a tool dropped.
    Dropped,
    /// The model, checked.
    Model(Box<AssetModel>),
}

/// `extras.orthoblend` of `src` with its packed arrays restored: `Ok(None)` when the file has
/// none, `Err(true)` when its data was dropped, `Err(false)` after a problem said why it does not
/// unpack.
fn unpack(src: &Source, out: &mut Problems) -> std::result::Result<Option<Value>, bool> {
    const AT: &str = "extras.orthoblend";
    let extras = src.member("extras").unwrap_or_default();
    let Some(mut o) = extras.get("orthoblend").cloned() else { return Ok(None) };
    let Some(obj) = o.as_object_mut() else {
        out.push(AT, "not an object", Some("the model's object, or nothing".into()));
        return Err(false);
    };
    let Some(data) = obj.remove("data") else { return Ok(Some(o)) };
    let Some(accessor) = src.doc.accessors().find(|a| a.name() == Some(ACCESSOR_NAME)) else { return Err(true) };
    let bytes = match u32_bytes(src, &accessor) {
        Ok(b) => b,
        Err(e) => {
            out.push(
                format!("accessors[{}]", accessor.index()),
                e,
                Some("the model's SCALAR unsigned 32-bit data".into()),
            );
            return Err(false);
        }
    };
    let matches = data["byteLength"].as_u64() == Some(bytes.len() as u64)
        && data["fnv1a"].as_str() == Some(format!("{:016x}", fnv1a(&bytes)).as_str());
    if !matches || bytes.len() % 8 != 0 {
        return Err(true);
    }
    let values: Vec<f64> =
        bytes.chunks_exact(8).map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]])).collect();
    if let Err(e) = unpack_value(&mut o, &values) {
        out.push(AT, e, None);
        return Err(false);
    }
    Ok(Some(o))
}

/// The model `src` carries, checked: every problem of it goes to `out` (and the model is then
/// not kept); an error for a model that does not read at all or is of a newer version.
pub(crate) fn carried(src: &Source, out: &mut Problems) -> Result<Carried> {
    let at = || Location::Json("extras.orthoblend".into());
    let json = match unpack(src, out) {
        Ok(None) => return Ok(Carried::None),
        Ok(Some(json)) => json,
        Err(true) => return Ok(Carried::Dropped),
        Err(false) => return Ok(Carried::None),
    };
    let version = json.get("version").and_then(Value::as_u64).unwrap_or(0);
    if version > MODEL_VERSION as u64 {
        return Err(Error::unsupported(
            &src.path,
            Location::Json("extras.orthoblend.version".into()),
            format!("model version {version}, newer than the {MODEL_VERSION} this orthoblend reads: update orthoblend"),
        ));
    }
    // The path of a value of the wrong type, or of an object without a field it needs.
    let unchecked: UncheckedModel = serde_path_to_error::deserialize(json).map_err(|e| {
        let at = match e.path().to_string() {
            p if p == "." => at(),
            p => Location::Json(format!("extras.orthoblend.{p}")),
        };
        Error::format(&src.path, at, format!("not an orthoblend model: {}", e.inner()))
    })?;
    let model = AssetModel::unchecked(unchecked);
    let before = out.list.len() + out.more;
    model.problems(out);
    Ok(if out.list.len() + out.more == before { Carried::Model(Box::new(model)) } else { Carried::None })
}

/// `extras.orthoblend` of `src` as checked, arrays unpacked, or `None` when it has none.
pub(crate) fn model_json(src: &Source) -> Option<Value> {
    src.model().ok().and_then(|m| serde_json::to_value(m).ok())
}

/// The bytes of a `SCALAR` unsigned 32-bit accessor, exactly (dense or sparse, any stride).
fn u32_bytes(src: &Source, a: &gltf::Accessor) -> std::result::Result<Vec<u8>, String> {
    if a.data_type() != gltf::accessor::DataType::U32 || a.dimensions() != gltf::accessor::Dimensions::Scalar {
        return Err(format!("accessor '{ACCESSOR_NAME}' is not SCALAR unsigned 32-bit"));
    }
    let count = a.count();
    let mut words;
    if let Some(view) = a.view() {
        let bytes = src.view_bytes(&view).map_err(|e| e.to_string())?;
        let stride = view.stride().unwrap_or(4);
        let word = |i: usize| {
            let o = a.offset() + i * stride;
            bytes.get(o..o + 4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        };
        words = (0..count)
            .map(word)
            .collect::<Option<Vec<u32>>>()
            .ok_or_else(|| format!("accessor '{ACCESSOR_NAME}' runs past its buffer view"))?;
    } else if count <= 1 << 27 {
        words = vec![0; count];
    } else {
        return Err(format!("accessor '{ACCESSOR_NAME}' claims {count} values without a buffer view"));
    }
    if let Some(sparse) = a.sparse() {
        let view = |v: &gltf::buffer::View| src.view_bytes(v).map_err(|e| e.to_string());
        let (iv, vv) = (view(&sparse.indices().view())?, view(&sparse.values().view())?);
        let (io, vo) = (sparse.indices().offset(), sparse.values().offset());
        let size = match sparse.indices().index_type() {
            gltf::accessor::sparse::IndexType::U8 => 1,
            gltf::accessor::sparse::IndexType::U16 => 2,
            gltf::accessor::sparse::IndexType::U32 => 4,
        };
        for k in 0..sparse.count() {
            let i = iv.get(io + k * size..io + (k + 1) * size).map(|b| match size {
                1 => b[0] as usize,
                2 => u16::from_le_bytes([b[0], b[1]]) as usize,
                _ => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize,
            });
            let v = vv.get(vo + k * 4..vo + k * 4 + 4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
            match (i, v) {
                (Some(i), Some(v)) if i < words.len() => words[i] = v,
                _ => return Err(format!("accessor '{ACCESSOR_NAME}': a sparse entry is out of range")),
            }
        }
    }
    Ok(words.iter().flat_map(|w| w.to_le_bytes()).collect())
}

/// The model `src` carries, or an error saying why there is none.
pub(crate) fn read(src: &Source) -> Result<AssetModel> {
    src.model().cloned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn packing_keeps_every_bit_and_leaves_small_and_integer_arrays_in_the_json() {
        let mut v = json!({
            "big": (0..40).map(|i| 1.0 / (i as f64 + 3.0)).collect::<Vec<f64>>(),
            "small": [0.5, 0.25],
            "counts": (0..40).collect::<Vec<u32>>(),
            "nested": [{ "basis": (0..20).map(|i| -(i as f64) * 1e-17 - 0.5).collect::<Vec<f64>>() }],
        });
        let original = v.clone();
        let mut bytes = Vec::new();
        pack_value(&mut v, &mut bytes);
        assert_eq!(bytes.len(), 60 * 8);
        assert_eq!(v["big"], json!({ "f64": [0, 40] }));
        assert_eq!(v["small"], original["small"]);
        assert_eq!(v["counts"], original["counts"]);
        let values: Vec<f64> = bytes.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap())).collect();
        unpack_value(&mut v, &values).unwrap();
        assert_eq!(v, original);
        let mut bad = json!({ "f64": [50, 20] });
        assert!(unpack_value(&mut bad, &values).unwrap_err().contains("runs past"));
    }
}
