//! Typed arrays and plain JS objects at the boundary.

use js_sys::{Array, Float32Array, Object, Reflect, Uint32Array, Uint8Array};
use wasm_bindgen::prelude::*;

/// `[x0, y0, z0, x1, ...]` as points; `what` names the argument in errors.
pub fn points(flat: &[f32], what: &str) -> Result<Vec<[f32; 3]>, JsError> {
    if flat.len() % 3 != 0 {
        return Err(JsError::new(&format!(
            "{what} has {} values, not a multiple of 3",
            flat.len()
        )));
    }
    Ok(flat.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect())
}

/// `[a0, b0, c0, a1, ...]` as triangles.
pub fn triangles(flat: &[u32], what: &str) -> Result<Vec<[u32; 3]>, JsError> {
    if flat.len() % 3 != 0 {
        return Err(JsError::new(&format!(
            "{what} has {} indices, not a multiple of 3",
            flat.len()
        )));
    }
    Ok(flat.chunks_exact(3).map(|f| [f[0], f[1], f[2]]).collect())
}

pub fn flat_f32<const N: usize>(rows: &[[f32; N]]) -> Float32Array {
    let flat: &[f32] = rows.as_flattened();
    Float32Array::from(flat)
}

pub fn flat_u32<const N: usize>(rows: &[[u32; N]]) -> Uint32Array {
    let flat: &[u32] = rows.as_flattened();
    Uint32Array::from(flat)
}

/// A plain object from key/value pairs.
pub fn object(fields: &[(&str, JsValue)]) -> JsValue {
    let obj = Object::new();
    for (key, value) in fields {
        // Setting a property on a fresh plain object cannot fail.
        let _ = Reflect::set(&obj, &JsValue::from_str(key), value);
    }
    obj.into()
}

/// A property of an options object: `None` when `options` is `undefined` or
/// `null`, or the property is absent, `undefined` or `null`.
pub fn property(options: &JsValue, key: &str) -> Result<Option<JsValue>, JsError> {
    if options.is_undefined() || options.is_null() {
        return Ok(None);
    }
    if !options.is_object() {
        return Err(JsError::new("options must be an object"));
    }
    let value = Reflect::get(options, &JsValue::from_str(key))
        .map_err(|_| JsError::new(&format!("cannot read option {key}")))?;
    Ok((!value.is_undefined() && !value.is_null()).then_some(value))
}

/// An optional non-negative integer option no larger than `max`.
pub fn integer(options: &JsValue, key: &str, max: f64) -> Result<Option<f64>, JsError> {
    let Some(value) = property(options, key)? else {
        return Ok(None);
    };
    match value.as_f64() {
        Some(x) if x.fract() == 0.0 && (0.0..=max).contains(&x) => Ok(Some(x)),
        _ => Err(JsError::new(&format!(
            "option {key} must be an integer from 0 to {max}, got {}",
            describe(&value)
        ))),
    }
}

/// An optional number option (its range is checked where it is used).
pub fn number(options: &JsValue, key: &str) -> Result<Option<f64>, JsError> {
    typed(options, key, "a number", JsValue::as_f64)
}

/// An optional string option.
pub fn string(options: &JsValue, key: &str) -> Result<Option<String>, JsError> {
    typed(options, key, "a string", JsValue::as_string)
}

/// An optional option of one JS type, read by `read`; `what` names the type
/// in the error.
fn typed<T>(
    options: &JsValue,
    key: &str,
    what: &str,
    read: impl Fn(&JsValue) -> Option<T>,
) -> Result<Option<T>, JsError> {
    let Some(value) = property(options, key)? else {
        return Ok(None);
    };
    read(&value).map(Some).ok_or_else(|| {
        JsError::new(&format!(
            "option {key} must be {what}, got {}",
            describe(&value)
        ))
    })
}

/// A short description of a JS value for error messages.
pub fn describe(value: &JsValue) -> String {
    if let Some(s) = value.as_string() {
        format!("{s:?}")
    } else if let Some(x) = value.as_f64() {
        format!("{x}")
    } else {
        value.js_typeof().as_string().unwrap_or_default()
    }
}

/// The bytes of a `Uint8Array` or an `ArrayBuffer`.
pub fn bytes(value: &JsValue, what: &str) -> Result<Vec<u8>, JsError> {
    if let Some(a) = value.dyn_ref::<Uint8Array>() {
        return Ok(a.to_vec());
    }
    if value.is_instance_of::<js_sys::ArrayBuffer>() {
        return Ok(Uint8Array::new(value).to_vec());
    }
    Err(JsError::new(&format!(
        "{what} must be a Uint8Array or an ArrayBuffer, got {}",
        describe(value)
    )))
}

/// A JS array of the given values.
pub fn array(values: impl IntoIterator<Item = JsValue>) -> Array {
    values.into_iter().collect()
}

/// The largest seed a JS number carries exactly (`Number.MAX_SAFE_INTEGER`).
pub const MAX_SEED: f64 = 9_007_199_254_740_991.0;

/// A seed given as a JS number: an integer from 0 to [`MAX_SEED`].
pub fn seed(x: f64) -> Result<u64, JsError> {
    if x.fract() == 0.0 && (0.0..=MAX_SEED).contains(&x) {
        Ok(x as u64)
    } else {
        Err(JsError::new(&format!(
            "seed must be an integer from 0 to {MAX_SEED}, got {x}"
        )))
    }
}
