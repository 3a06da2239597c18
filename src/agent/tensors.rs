//! What a learner saves and loads: its trained parameters as named tensors, shaped as a
//! PyTorch state_dict holds them.
//!
//! Invariant: [`Tensors::load_f32`] and [`Tensors::load_f64`] refuse a tensor whose name,
//! dtype or shape is not the one asked for, so a file never loads into the wrong place.

use crate::nn::TensorSlot;

/// The values of one tensor.
#[derive(Debug, Clone, PartialEq)]
pub enum TensorData {
    /// 32-bit floats (network parameters).
    F32(Vec<f32>),
    /// 64-bit floats (tables and tile weights).
    F64(Vec<f64>),
}

impl TensorData {
    /// The dtype's safetensors name.
    pub fn dtype(&self) -> &'static str {
        match self {
            TensorData::F32(_) => "F32",
            TensorData::F64(_) => "F64",
        }
    }
    /// Number of values.
    pub fn len(&self) -> usize {
        match self {
            TensorData::F32(v) => v.len(),
            TensorData::F64(v) => v.len(),
        }
    }
    /// True when there are no values.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// One named tensor.
#[derive(Debug, Clone, PartialEq)]
pub struct Tensor {
    /// State_dict name.
    pub name: String,
    /// Shape (row-major).
    pub shape: Vec<usize>,
    /// Values.
    pub data: TensorData,
}

/// A learner's saved parameters, in the order the learner wrote them.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Tensors(pub Vec<Tensor>);

/// Why saved tensors do not load into a learner.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TensorError {
    /// The learner's family does not save its parameters.
    #[error("this learner does not save or load its parameters")]
    NotSaved,
    /// A tensor the learner needs is not in the file.
    #[error("tensor `{0}` is missing")]
    Missing(String),
    /// A tensor has another shape than the learner's.
    #[error("tensor `{name}` has shape {got:?}, the agent needs {want:?}")]
    Shape {
        /// Tensor name.
        name: String,
        /// The learner's shape.
        want: Vec<usize>,
        /// The file's shape.
        got: Vec<usize>,
    },
    /// A tensor has another dtype than the learner's.
    #[error("tensor `{name}` is {got}, the agent needs {want}")]
    Dtype {
        /// Tensor name.
        name: String,
        /// The learner's dtype.
        want: &'static str,
        /// The file's dtype.
        got: &'static str,
    },
    /// A tensor in the file is not one the learner has.
    #[error("tensor `{0}` is not part of this agent")]
    Unexpected(String),
}

impl Tensors {
    /// Adds a tensor of 32-bit values.
    pub fn push_f32(&mut self, name: impl Into<String>, shape: Vec<usize>, v: &[f32]) {
        self.0.push(Tensor {
            name: name.into(),
            shape,
            data: TensorData::F32(v.to_vec()),
        });
    }
    /// Adds a tensor of 64-bit values.
    pub fn push_f64(&mut self, name: impl Into<String>, shape: Vec<usize>, v: &[f64]) {
        self.0.push(Tensor {
            name: name.into(),
            shape,
            data: TensorData::F64(v.to_vec()),
        });
    }
    /// Adds each slot of a flat parameter vector as its own tensor.
    pub fn push_slots(&mut self, slots: &[TensorSlot], params: &[f32]) {
        for s in slots {
            self.push_f32(s.name.clone(), s.shape.clone(), &params[s.range()]);
        }
    }
    /// The tensor named `name`.
    pub fn get(&self, name: &str) -> Option<&Tensor> {
        self.0.iter().find(|t| t.name == name)
    }
    fn checked(
        &self,
        name: &str,
        shape: &[usize],
        want: &'static str,
    ) -> Result<&Tensor, TensorError> {
        let t = self
            .get(name)
            .ok_or_else(|| TensorError::Missing(name.to_string()))?;
        if t.data.dtype() != want {
            return Err(TensorError::Dtype {
                name: name.to_string(),
                want,
                got: t.data.dtype(),
            });
        }
        if t.shape != shape || t.data.len() != shape.iter().product::<usize>() {
            return Err(TensorError::Shape {
                name: name.to_string(),
                want: shape.to_vec(),
                got: t.shape.clone(),
            });
        }
        Ok(t)
    }
    /// Copies the tensor `name` of `shape` and `T`'s dtype into `out` (whose length is the
    /// shape's).
    fn load<T: Element>(
        &self,
        name: &str,
        shape: &[usize],
        out: &mut [T],
    ) -> Result<(), TensorError> {
        match T::values(&self.checked(name, shape, T::DTYPE)?.data) {
            Some(v) if v.len() == out.len() => {
                out.copy_from_slice(v);
                Ok(())
            }
            _ => Err(TensorError::Shape {
                name: name.to_string(),
                want: vec![out.len()],
                got: shape.to_vec(),
            }),
        }
    }
    /// Copies the 32-bit tensor `name` of `shape` into `out` (whose length is the shape's).
    pub fn load_f32(
        &self,
        name: &str,
        shape: &[usize],
        out: &mut [f32],
    ) -> Result<(), TensorError> {
        self.load(name, shape, out)
    }
    /// Copies the 64-bit tensor `name` of `shape` into `out`.
    pub fn load_f64(
        &self,
        name: &str,
        shape: &[usize],
        out: &mut [f64],
    ) -> Result<(), TensorError> {
        self.load(name, shape, out)
    }
    /// Copies every slot of a network into its flat parameter vector.
    pub fn load_slots(&self, slots: &[TensorSlot], params: &mut [f32]) -> Result<(), TensorError> {
        for s in slots {
            self.load_f32(&s.name, &s.shape, &mut params[s.range()])?;
        }
        Ok(())
    }
    /// Refuses tensors other than `names` (a file of another agent kind).
    pub fn only(&self, names: &[&str]) -> Result<(), TensorError> {
        match self.0.iter().find(|t| !names.contains(&t.name.as_str())) {
            Some(t) => Err(TensorError::Unexpected(t.name.clone())),
            None => Ok(()),
        }
    }
    /// The names of every tensor, in order.
    pub fn names(&self) -> Vec<&str> {
        self.0.iter().map(|t| t.name.as_str()).collect()
    }
}

/// A value type tensors hold.
trait Element: Copy {
    const DTYPE: &'static str;
    fn values(d: &TensorData) -> Option<&[Self]>;
}

impl Element for f32 {
    const DTYPE: &'static str = "F32";
    fn values(d: &TensorData) -> Option<&[f32]> {
        match d {
            TensorData::F32(v) => Some(v),
            TensorData::F64(_) => None,
        }
    }
}

impl Element for f64 {
    const DTYPE: &'static str = "F64";
    fn values(d: &TensorData) -> Option<&[f64]> {
        match d {
            TensorData::F64(v) => Some(v),
            TensorData::F32(_) => None,
        }
    }
}

/// Names of a network's slots.
pub(crate) fn slot_names(slots: &[TensorSlot]) -> Vec<&str> {
    slots.iter().map(|s| s.name.as_str()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refuses_wrong_name_dtype_and_shape() {
        let mut t = Tensors::default();
        t.push_f32("w", vec![2, 3], &[1.0; 6]);
        t.push_f64("q", vec![4], &[0.5; 4]);
        let mut out = [0f32; 6];
        t.load_f32("w", &[2, 3], &mut out).unwrap();
        assert_eq!(out, [1.0; 6]);
        assert_eq!(
            t.load_f32("w", &[3, 2], &mut out),
            Err(TensorError::Shape {
                name: "w".into(),
                want: vec![3, 2],
                got: vec![2, 3]
            })
        );
        assert!(matches!(
            t.load_f32("q", &[4], &mut [0.0; 4]),
            Err(TensorError::Dtype { .. })
        ));
        assert_eq!(
            t.load_f64("x", &[1], &mut [0.0]),
            Err(TensorError::Missing("x".into()))
        );
        assert_eq!(t.only(&["w"]), Err(TensorError::Unexpected("q".into())));
        assert!(t.only(&["w", "q"]).is_ok());
    }
}
