//! The paper's network: three 3x3 convolutions (16, 32, 64 channels, ReLU,
//! 2x2 max-pool after the first two, global average pool after the third)
//! and a linear layer to the J joint angles.

use candle_core::{DType, Device, Module, Tensor, Var};
use candle_nn::{Conv2d, Conv2dConfig, Linear};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{Result, StoredModelError};

/// Channels of the three convolutions.
const CHANNELS: [usize; 4] = [1, 16, 32, 64];

/// A parameter tensor in a serde-friendly form.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct StoredTensor {
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
}

/// The trainable network (clones share the parameter storage).
#[derive(Clone)]
pub(crate) struct Network {
    convs: Vec<Conv2d>,
    head: Linear,
    vars: Vec<Var>,
}

impl Network {
    /// A network with PyTorch's default initialisation (uniform in
    /// ±1/sqrt(fan_in) for weights and biases), drawn from `rng`.
    pub fn init(joints: usize, rng: &mut ChaCha8Rng) -> Result<Self> {
        let mut shapes = Vec::new();
        for layer in 0..3 {
            shapes.push(vec![CHANNELS[layer + 1], CHANNELS[layer], 3, 3]);
            shapes.push(vec![CHANNELS[layer + 1]]);
        }
        shapes.push(vec![joints, CHANNELS[3]]);
        shapes.push(vec![joints]);
        let stored: Vec<StoredTensor> = shapes
            .chunks(2)
            .flat_map(|pair| {
                let fan_in: usize = pair[0][1..].iter().product();
                let bound = 1.0 / (fan_in as f32).sqrt();
                pair.iter()
                    .map(|shape| StoredTensor {
                        shape: shape.clone(),
                        data: (0..shape.iter().product::<usize>()).map(|_| rng.random_range(-bound..bound)).collect(),
                    })
                    .collect::<Vec<_>>()
            })
            .collect();
        Self::from_stored(&stored, joints)
    }

    /// Rebuilds a network from its stored parameters.
    pub fn from_stored(stored: &[StoredTensor], joints: usize) -> Result<Self> {
        if stored.len() != 8 {
            return Err(StoredModelError::ParameterCount { found: stored.len(), expected: 8 }.into());
        }
        let mut vars = Vec::with_capacity(8);
        for (index, tensor) in stored.iter().enumerate() {
            let expected = expected_shape(index, joints);
            if tensor.shape != expected || tensor.data.len() != expected.iter().product::<usize>() {
                let (shape, values) = (tensor.shape.clone(), tensor.data.len());
                return Err(StoredModelError::ParameterShape { index, shape, values, expected }.into());
            }
            if tensor.data.iter().any(|x| !x.is_finite()) {
                return Err(StoredModelError::NonFiniteParameter { index }.into());
            }
            let value = Tensor::from_vec(tensor.data.clone(), tensor.shape.as_slice(), &Device::Cpu)?;
            vars.push(Var::from_tensor(&value)?);
        }
        let config = Conv2dConfig { padding: 1, ..Default::default() };
        let convs = (0..3)
            .map(|l| Conv2d::new(vars[2 * l].as_tensor().clone(), Some(vars[2 * l + 1].as_tensor().clone()), config))
            .collect();
        let head = Linear::new(vars[6].as_tensor().clone(), Some(vars[7].as_tensor().clone()));
        Ok(Self { convs, head, vars })
    }

    /// The parameters, for the optimiser.
    pub fn vars(&self) -> Vec<Var> {
        self.vars.clone()
    }

    /// The parameters' current values.
    pub fn to_stored(&self) -> Result<Vec<StoredTensor>> {
        self.vars
            .iter()
            .map(|var| {
                let tensor = var.as_tensor();
                Ok(StoredTensor { shape: tensor.dims().to_vec(), data: tensor.flatten_all()?.to_vec1::<f32>()? })
            })
            .collect()
    }

    /// `(batch, 1, height, width)` inputs to `(batch, joints)` outputs.
    pub fn forward(&self, input: &Tensor) -> Result<Tensor> {
        let x = self.convs[0].forward(input)?.relu()?.max_pool2d(2)?;
        let x = self.convs[1].forward(&x)?.relu()?.max_pool2d(2)?;
        let x = self.convs[2].forward(&x)?.relu()?;
        // Adaptive average pooling to 1 x 1: the mean over height and width.
        let x = x.mean((2, 3))?;
        Ok(self.head.forward(&x)?.to_dtype(DType::F32)?)
    }
}

fn expected_shape(index: usize, joints: usize) -> Vec<usize> {
    match index {
        0 | 2 | 4 => vec![CHANNELS[index / 2 + 1], CHANNELS[index / 2], 3, 3],
        1 | 3 | 5 => vec![CHANNELS[index / 2 + 1]],
        6 => vec![joints, CHANNELS[3]],
        _ => vec![joints],
    }
}
