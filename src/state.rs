//! The byte form of a component's mutable state, for mid-trial checkpoints: what an
//! environment, a learner or a buffer needs to continue exactly where it stopped.
//!
//! Uses `postcard` (serde, compact varints, floats as their exact little-endian bits), so a
//! restored value continues bit for bit; configuration and derived layouts are not saved but
//! rebuilt from the config, and workspaces start empty.

use serde::{Deserialize, Serialize};

/// Why a state cannot be saved or restored.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum StateError {
    /// The component keeps no checkpointable state.
    #[error("{0} cannot be checkpointed mid-trial")]
    Unsupported(String),
    /// The bytes are not a state of this component.
    #[error("the saved state of {what} does not decode: {message}")]
    Decode {
        /// The component.
        what: &'static str,
        /// The decoder's message.
        message: String,
    },
}

/// The bytes of `value`.
pub fn encode<T: Serialize + ?Sized>(value: &T) -> Vec<u8> {
    // Serializing plain data into a Vec cannot fail: postcard only fails on a full buffer,
    // or on sequences of unknown length, which serde's derives never give.
    postcard::to_stdvec(value).unwrap_or_default()
}

/// `value` back from [`encode`]'s bytes; `what` names the component in errors.
pub fn decode<'a, T: Deserialize<'a>>(
    bytes: &'a [u8],
    what: &'static str,
) -> Result<T, StateError> {
    postcard::from_bytes(bytes).map_err(|e| StateError::Decode {
        what,
        message: e.to_string(),
    })
}

/// A value from the front of `bytes`, and the bytes after it.
pub fn decode_prefix<'a, T: Deserialize<'a>>(
    bytes: &'a [u8],
    what: &'static str,
) -> Result<(T, &'a [u8]), StateError> {
    postcard::take_from_bytes(bytes).map_err(|e| StateError::Decode {
        what,
        message: e.to_string(),
    })
}

/// `save_state` / `load_state` of a component whose mutable state is the listed fields.
macro_rules! fields_state {
    ($what:literal; $($field:ident),+) => {
        fn save_state(&self) -> Result<Vec<u8>, $crate::state::StateError> {
            Ok($crate::state::encode(&($(&self.$field,)+)))
        }
        fn load_state(&mut self, bytes: &[u8]) -> Result<(), $crate::state::StateError> {
            ($(self.$field,)+) = $crate::state::decode(bytes, $what)?;
            Ok(())
        }
    };
}
pub(crate) use fields_state;

/// `save_state` / `load_state` of a wrapper: the listed fields, then its `inner`'s state.
macro_rules! wrapper_state {
    ($what:literal; $($field:ident),+) => {
        fn save_state(&self) -> Result<Vec<u8>, $crate::state::StateError> {
            let inner = self.inner.save_state()?;
            Ok($crate::state::encode(&($(&self.$field,)+ inner)))
        }
        fn load_state(&mut self, bytes: &[u8]) -> Result<(), $crate::state::StateError> {
            let inner: Vec<u8>;
            ($(self.$field,)+ inner) = $crate::state::decode(bytes, $what)?;
            self.inner.load_state(&inner)
        }
    };
}
pub(crate) use wrapper_state;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floats_come_back_bit_for_bit() {
        let v = (
            vec![0.1f32, f32::MIN_POSITIVE / 3.0, -0.0, f32::INFINITY],
            1e-300f64,
            u128::MAX,
        );
        let back: (Vec<f32>, f64, u128) = decode(&encode(&v), "test").unwrap();
        assert_eq!(
            back.0.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            v.0.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
        );
        assert_eq!((back.1.to_bits(), back.2), (v.1.to_bits(), v.2));
        assert!(matches!(
            decode::<(Vec<f32>, f64, u128)>(&encode(&v)[..3], "test"),
            Err(StateError::Decode { .. })
        ));
    }
}
