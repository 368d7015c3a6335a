//! The `*.io.npz` reference files of the exported models, shared by the
//! model tests (each test crate uses a part of it).
#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::Path;

use nexus_engine::model::Tensor;

/// One array of a reference file: float32 (float64 narrowed), int64
/// (int32 widened) or bool, with its shape.
pub enum Array {
    F32(Vec<usize>, Vec<f32>),
    I64(Vec<usize>, Vec<i64>),
    Bool(Vec<usize>, Vec<bool>),
}

impl Array {
    pub fn shape(&self) -> &[usize] {
        match self {
            Array::F32(s, _) | Array::I64(s, _) | Array::Bool(s, _) => s,
        }
    }

    pub fn tensor(&self) -> Tensor {
        match self {
            Array::F32(s, v) => Tensor::from_shape(s, v).unwrap(),
            Array::I64(s, v) => Tensor::from_shape(s, v).unwrap(),
            Array::Bool(s, v) => Tensor::from_shape(s, v).unwrap(),
        }
    }

    pub fn f32s(&self) -> &[f32] {
        match self {
            Array::F32(_, v) => v,
            _ => panic!("expected a float32 array"),
        }
    }

    /// The values as f32, integers converted (indices such as `faces`).
    pub fn to_f32s(&self) -> Vec<f32> {
        match self {
            Array::F32(_, v) => v.clone(),
            Array::I64(_, v) => v.iter().map(|&x| x as f32).collect(),
            Array::Bool(_, v) => v.iter().map(|&x| f32::from(u8::from(x))).collect(),
        }
    }
}

pub fn read_npz(path: &Path) -> BTreeMap<String, Array> {
    let mut npz =
        npyz::npz::NpzArchive::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let names: Vec<String> = npz.array_names().map(str::to_string).collect();
    let mut out = BTreeMap::new();
    for n in names {
        let npy = npz.by_name(&n).unwrap().unwrap();
        let shape: Vec<usize> = npy.shape().iter().map(|&d| d as usize).collect();
        let dtype = match npy.dtype() {
            npyz::DType::Plain(ty) => ty.to_string(),
            other => panic!("{n}: unsupported dtype {other:?}"),
        };
        let array = match dtype.trim_start_matches(['<', '=', '|']) {
            "f4" => Array::F32(shape, npy.into_vec::<f32>().unwrap()),
            "f8" => Array::F32(
                shape,
                npy.into_vec::<f64>()
                    .unwrap()
                    .into_iter()
                    .map(|x| x as f32)
                    .collect(),
            ),
            "i4" => Array::I64(
                shape,
                npy.into_vec::<i32>()
                    .unwrap()
                    .into_iter()
                    .map(i64::from)
                    .collect(),
            ),
            "i8" => Array::I64(shape, npy.into_vec::<i64>().unwrap()),
            "b1" => Array::Bool(shape, npy.into_vec::<bool>().unwrap()),
            other => panic!("{n}: unsupported dtype {other}"),
        };
        out.insert(n, array);
    }
    out
}
