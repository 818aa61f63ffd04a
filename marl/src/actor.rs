//! The trained actor in plain Rust: a multilayer perceptron (observation → hidden → hidden →
//! 9 logits, ReLU between) read from the safetensors file the trainer writes, run greedily on a
//! robot's own observation. No libtorch: robots and the run loop need none. The trainer uses
//! the same code to act, with its weights copied in after each update.

use std::path::Path;

use safetensors::{Dtype, SafeTensors};

use crate::MarlError;

/// Largest weights file read (two 64-wide actors are ~70 kB; checkpoints with critics a few MB).
pub const MAX_WEIGHTS_BYTES: u64 = 256 << 20;
/// Widest layer accepted.
pub const MAX_WIDTH: usize = 4096;

/// A dense layer, `out × in` weights row-major (PyTorch's layout).
#[derive(Debug, Clone, PartialEq)]
pub struct Dense {
    pub inputs: usize,
    pub outputs: usize,
    pub weight: Vec<f32>,
    pub bias: Vec<f32>,
}

impl Dense {
    fn apply(&self, x: &[f32], y: &mut [f32], relu: bool) {
        for (o, out) in y.iter_mut().enumerate().take(self.outputs) {
            let row = &self.weight[o * self.inputs..(o + 1) * self.inputs];
            let s = self.bias[o] + row.iter().zip(x).map(|(w, v)| w * v).sum::<f32>();
            *out = if relu { s.max(0.0) } else { s };
        }
    }
}

/// An actor network with its scratch buffers (so acting allocates nothing).
#[derive(Debug, Clone, PartialEq)]
pub struct Actor {
    layers: Vec<Dense>,
    scratch: [Vec<f32>; 2],
}

impl Actor {
    /// An actor from its layers, checked for matching widths.
    pub fn new(layers: Vec<Dense>) -> Result<Self, MarlError> {
        if layers.is_empty() {
            return Err(MarlError::Config(
                "an actor needs at least one layer".into(),
            ));
        }
        for (k, l) in layers.iter().enumerate() {
            let ok = l.inputs > 0
                && l.outputs > 0
                && l.inputs <= MAX_WIDTH
                && l.outputs <= MAX_WIDTH
                && l.weight.len() == l.inputs * l.outputs
                && l.bias.len() == l.outputs
                && (k == 0 || layers[k - 1].outputs == l.inputs);
            if !ok {
                return Err(MarlError::Config(format!(
                    "layer {k}: {} weights and {} biases do not make a {}→{} layer{}",
                    l.weight.len(),
                    l.bias.len(),
                    l.inputs,
                    l.outputs,
                    match k {
                        0 => String::new(),
                        _ => format!(" after a layer of {}", layers[k - 1].outputs),
                    }
                )));
            }
            if l.weight.iter().chain(&l.bias).any(|v| !v.is_finite()) {
                return Err(MarlError::Config(format!(
                    "layer {k}: a weight is not finite"
                )));
            }
        }
        let widest = layers.iter().map(|l| l.outputs).max().unwrap_or(0);
        Ok(Self {
            layers,
            scratch: [vec![0.0; widest], vec![0.0; widest]],
        })
    }

    pub fn inputs(&self) -> usize {
        self.layers[0].inputs
    }
    pub fn outputs(&self) -> usize {
        self.layers[self.layers.len() - 1].outputs
    }
    pub fn layers(&self) -> &[Dense] {
        &self.layers
    }
    /// Mutable layers, for the trainer to copy fresh weights in (shapes must not change).
    pub fn layers_mut(&mut self) -> &mut [Dense] {
        &mut self.layers
    }

    /// The logits for observation `obs`.
    pub fn logits(&mut self, obs: &[f32]) -> &[f32] {
        let n = self.layers.len();
        let [a, b] = &mut self.scratch;
        for (k, layer) in self.layers.iter().enumerate() {
            let (x, y): (&[f32], &mut [f32]) = match k {
                0 => (obs, &mut a[..]),
                _ if k % 2 == 1 => (&a[..], &mut b[..]),
                _ => (&b[..], &mut a[..]),
            };
            layer.apply(x, y, k + 1 < n);
        }
        let out = if n % 2 == 1 {
            &self.scratch[0]
        } else {
            &self.scratch[1]
        };
        &out[..self.outputs()]
    }

    /// The greedy action: the index of the largest logit (the first on ties).
    pub fn act(&mut self, obs: &[f32]) -> usize {
        argmax(self.logits(obs))
    }

    /// A sample of the policy as trained: argmax(logits + Gumbel noise), the hard
    /// Gumbel-softmax draw.
    pub fn sample(&mut self, obs: &[f32], rng: &mut impl rand::Rng) -> usize {
        let mut best = (f32::NEG_INFINITY, 0);
        for (k, &l) in self.logits(obs).iter().enumerate() {
            let v = l + gumbel(rng);
            if v > best.0 {
                best = (v, k);
            }
        }
        best.1
    }

    /// Reads actor `agent` from a safetensors file: tensors `actor.{agent}.{k}.weight` and
    /// `actor.{agent}.{k}.bias`, f32, for k = 0, 1, …
    pub fn load(path: &Path, agent: usize) -> Result<Self, MarlError> {
        let bytes = userfile::open(path, MAX_WEIGHTS_BYTES)
            .and_then(|mut f| {
                let mut v = Vec::new();
                std::io::Read::read_to_end(&mut f, &mut v).map(|_| v)
            })
            .map_err(|e| MarlError::Io(format!("{}: {e}", path.display())))?;
        Self::from_safetensors(&bytes, agent)
            .map_err(|e| MarlError::Io(format!("{}: {e}", path.display())))
    }

    /// Actor `agent` from safetensors bytes.
    pub fn from_safetensors(bytes: &[u8], agent: usize) -> Result<Self, MarlError> {
        let st = SafeTensors::deserialize(bytes)
            .map_err(|e| MarlError::Io(format!("not a safetensors file: {e:?}")))?;
        let mut layers = Vec::new();
        while let Ok(w) = st.tensor(&format!("actor.{agent}.{}.weight", layers.len())) {
            let k = layers.len();
            let b = st.tensor(&format!("actor.{agent}.{k}.bias")).map_err(|_| {
                MarlError::Io(format!("actor.{agent}.{k}.weight has no bias tensor"))
            })?;
            let (shape, bshape) = (w.shape().to_vec(), b.shape().to_vec());
            if w.dtype() != Dtype::F32
                || b.dtype() != Dtype::F32
                || shape.len() != 2
                || bshape.len() != 1
            {
                return Err(MarlError::Io(format!(
                    "actor.{agent}.{k}: expected f32 weights [out, in] and bias [out], got {:?} {shape:?} and {:?} {bshape:?}",
                    w.dtype(),
                    b.dtype()
                )));
            }
            layers.push(Dense {
                inputs: shape[1],
                outputs: shape[0],
                weight: f32s(w.data()),
                bias: f32s(b.data()),
            });
        }
        if layers.is_empty() {
            return Err(MarlError::Io(format!(
                "no tensor actor.{agent}.0.weight (is this a weights file of the trainer, with agent {agent}?)"
            )));
        }
        Self::new(layers)
    }
}

/// A standard Gumbel draw, −ln(−ln U) with U in (0, 1).
pub fn gumbel(rng: &mut impl rand::Rng) -> f32 {
    let u: f32 = rng.random_range(f32::MIN_POSITIVE..1.0);
    -(-u.ln()).ln()
}

/// Little-endian f32s from bytes (safetensors' byte order).
fn f32s(bytes: &[u8]) -> Vec<f32> {
    bytes
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

/// Index of the largest value, the first on ties (PyTorch's argmax on CPU does the same).
pub fn argmax(v: &[f32]) -> usize {
    let mut best = 0;
    for (i, &x) in v.iter().enumerate() {
        if x > v[best] {
            best = i;
        }
    }
    best
}

/// Writes actors as safetensors bytes under the names [`Actor::load`] reads.
pub fn to_safetensors(actors: &[Actor]) -> Vec<u8> {
    let mut named: Vec<(String, Vec<usize>, Vec<u8>)> = Vec::new();
    for (i, a) in actors.iter().enumerate() {
        for (k, l) in a.layers.iter().enumerate() {
            named.push((
                format!("actor.{i}.{k}.weight"),
                vec![l.outputs, l.inputs],
                bytes(&l.weight),
            ));
            named.push((
                format!("actor.{i}.{k}.bias"),
                vec![l.outputs],
                bytes(&l.bias),
            ));
        }
    }
    let views: Vec<(String, safetensors::tensor::TensorView<'_>)> = named
        .iter()
        .map(|(n, s, d)| {
            let view = safetensors::tensor::TensorView::new(Dtype::F32, s.clone(), d)
                .expect("shape and data agree by construction");
            (n.clone(), view)
        })
        .collect();
    safetensors::tensor::serialize(views, &None).expect("f32 tensors serialise")
}

fn bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn layer(inputs: usize, outputs: usize, f: impl Fn(usize) -> f32) -> Dense {
        Dense {
            inputs,
            outputs,
            weight: (0..inputs * outputs).map(&f).collect(),
            bias: (0..outputs).map(|o| 0.1 * o as f32 - 0.2).collect(),
        }
    }

    #[test]
    fn forward_matches_a_hand_computed_two_layer_net() {
        // 2 → 2 (ReLU) → 1: W1 = [[1, -1], [2, 0.5]], b1 = [-0.2, -0.1]; W2 = [[1, -2]], b2 = [-0.2].
        let mut a = Actor::new(vec![
            Dense {
                inputs: 2,
                outputs: 2,
                weight: vec![1.0, -1.0, 2.0, 0.5],
                bias: vec![-0.2, -0.1],
            },
            Dense {
                inputs: 2,
                outputs: 1,
                weight: vec![1.0, -2.0],
                bias: vec![-0.2],
            },
        ])
        .unwrap();
        // x = [0.5, 1]: h = relu([0.5 − 1 − 0.2, 1 + 0.5 − 0.1]) = [0, 1.4]; y = −2.8 − 0.2.
        assert!((a.logits(&[0.5, 1.0])[0] + 3.0).abs() < 1e-6);
    }

    #[test]
    fn safetensors_round_trip_and_three_layers() {
        let a = Actor::new(vec![
            layer(55, 64, |i| ((i * 7919) % 13) as f32 * 0.01 - 0.06),
            layer(64, 64, |i| ((i * 104729) % 11) as f32 * 0.01 - 0.05),
            layer(64, 9, |i| ((i * 31) % 7) as f32 * 0.02 - 0.06),
        ])
        .unwrap();
        let bytes = to_safetensors(&[a.clone(), a.clone()]);
        let mut b = Actor::from_safetensors(&bytes, 1).unwrap();
        assert_eq!(b, a);
        let obs: Vec<f32> = (0..55).map(|i| (i as f32 * 0.37).sin()).collect();
        let mut a = a;
        assert_eq!(a.logits(&obs), b.logits(&obs));
        assert!(Actor::from_safetensors(&bytes, 2).is_err());
        assert!(Actor::from_safetensors(b"garbage", 0).is_err());
    }

    #[test]
    fn mismatched_layers_are_errors() {
        assert!(Actor::new(vec![layer(3, 4, |_| 0.0), layer(5, 2, |_| 0.0)]).is_err());
        let mut l = layer(3, 4, |_| 0.0);
        l.weight[0] = f32::NAN;
        assert!(Actor::new(vec![l]).is_err());
    }
}
