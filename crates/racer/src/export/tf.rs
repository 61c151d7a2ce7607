//! The policy as a frozen TensorFlow GraphDef (`model.pb`), written node by node: weights
//! are `Const` nodes, images NHWC (`Conv2D` on TensorFlow's CPU kernels needs NHWC), the
//! input placeholders and the output named as the DeepRacer car's inference node looks
//! them up (see `super` for the names and their sources).

use super::net::{Camera, Conv, Dense, Head, Lidar, PolicyNet};
use super::proto::{
    attr_value::Value, tensor_shape_proto::Dim, tf_dtype, AttrValue, GraphDef, ListValue, NodeDef, TensorShapeProto,
    TfTensorProto, VersionDef,
};
use super::{input_name, OUTPUT_NAME};
use prost::Message;
use std::collections::BTreeMap;

/// Builds the graph one node at a time; names are `scope/op_k`.
struct Builder {
    nodes: Vec<NodeDef>,
    count: usize,
}

fn attr(v: Value) -> AttrValue {
    AttrValue { value: Some(v) }
}

fn shape(dims: &[i64]) -> TensorShapeProto {
    TensorShapeProto {
        dim: dims.iter().map(|&size| Dim { size }).collect(),
    }
}

fn t_float() -> (String, AttrValue) {
    ("T".into(), attr(Value::Type(tf_dtype::FLOAT)))
}

impl Builder {
    fn fresh(&mut self, scope: &str, op: &str) -> String {
        self.count += 1;
        format!("{scope}/{op}_{}", self.count)
    }

    fn node(&mut self, name: String, op: &str, input: Vec<String>, attrs: Vec<(String, AttrValue)>) -> String {
        self.nodes.push(NodeDef {
            name: name.clone(),
            op: op.into(),
            input,
            attr: attrs.into_iter().collect::<BTreeMap<_, _>>(),
        });
        name
    }

    fn placeholder(&mut self, name: &str, dims: &[i64]) -> String {
        self.node(
            name.into(),
            "Placeholder",
            vec![],
            vec![
                ("dtype".into(), attr(Value::Type(tf_dtype::FLOAT))),
                ("shape".into(), attr(Value::Shape(shape(dims)))),
            ],
        )
    }

    fn constant(&mut self, scope: &str, dtype: i32, dims: &[i64], content: Vec<u8>) -> String {
        let name = self.fresh(scope, "Const");
        let tensor = TfTensorProto {
            dtype,
            tensor_shape: Some(shape(dims)),
            tensor_content: content,
        };
        self.node(
            name,
            "Const",
            vec![],
            vec![
                ("dtype".into(), attr(Value::Type(dtype))),
                ("value".into(), attr(Value::Tensor(tensor))),
            ],
        )
    }

    fn const_f32(&mut self, scope: &str, dims: &[i64], values: &[f32]) -> String {
        let bytes = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        self.constant(scope, tf_dtype::FLOAT, dims, bytes)
    }

    fn const_i32(&mut self, scope: &str, values: &[i32]) -> String {
        let bytes = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        self.constant(scope, tf_dtype::INT32, &[values.len() as i64], bytes)
    }

    fn scalar_i32(&mut self, scope: &str, v: i32) -> String {
        self.constant(scope, tf_dtype::INT32, &[], v.to_le_bytes().to_vec())
    }

    fn unary(&mut self, scope: &str, op: &str, x: String) -> String {
        let name = self.fresh(scope, op);
        self.node(name, op, vec![x], vec![t_float()])
    }

    fn binary(&mut self, scope: &str, op: &str, a: String, b: String) -> String {
        let name = self.fresh(scope, op);
        self.node(name, op, vec![a, b], vec![t_float()])
    }

    fn reshape(&mut self, scope: &str, x: String, dims: &[i32]) -> String {
        let s = self.const_i32(scope, dims);
        let name = self.fresh(scope, "Reshape");
        self.node(
            name,
            "Reshape",
            vec![x, s],
            vec![t_float(), ("Tshape".into(), attr(Value::Type(tf_dtype::INT32)))],
        )
    }

    fn transpose(&mut self, scope: &str, x: String, perm: &[i32]) -> String {
        let p = self.const_i32(scope, perm);
        let name = self.fresh(scope, "Transpose");
        self.node(
            name,
            "Transpose",
            vec![x, p],
            vec![t_float(), ("Tperm".into(), attr(Value::Type(tf_dtype::INT32)))],
        )
    }

    fn concat(&mut self, scope: &str, xs: Vec<String>, axis: i32) -> String {
        let n = xs.len() as i64;
        let a = self.scalar_i32(scope, axis);
        let name = self.fresh(scope, "ConcatV2");
        let mut input = xs;
        input.push(a);
        self.node(
            name,
            "ConcatV2",
            input,
            vec![
                t_float(),
                ("N".into(), attr(Value::I(n))),
                ("Tidx".into(), attr(Value::Type(tf_dtype::INT32))),
            ],
        )
    }

    /// NHWC `Conv2D` + `BiasAdd` + `Relu`; a 1-D conv is a 2-D one over `[1, 1, L, C]`.
    fn conv_relu(&mut self, scope: &str, x: String, c: &Conv, two_d: bool) -> String {
        let (kh, kw) = if two_d { (c.kernel, c.kernel) } else { (1, c.kernel) };
        // PyTorch [out, in, kh, kw] → TensorFlow HWIO [kh, kw, in, out].
        let mut hwio = vec![0f32; c.w.len()];
        for o in 0..c.out_ch {
            for i in 0..c.in_ch {
                for y in 0..kh {
                    for xk in 0..kw {
                        let src = ((o * c.in_ch + i) * kh + y) * kw + xk;
                        let dst = ((y * kw + xk) * c.in_ch + i) * c.out_ch + o;
                        hwio[dst] = c.w[src];
                    }
                }
            }
        }
        let w = self.const_f32(scope, &[kh as i64, kw as i64, c.in_ch as i64, c.out_ch as i64], &hwio);
        let s = c.stride as i64;
        let strides = if two_d { vec![1, s, s, 1] } else { vec![1, 1, s, 1] };
        let name = self.fresh(scope, "Conv2D");
        let conv = self.node(
            name,
            "Conv2D",
            vec![x, w],
            vec![
                t_float(),
                ("strides".into(), attr(Value::List(ListValue { i: strides }))),
                ("padding".into(), attr(Value::S(b"VALID".to_vec()))),
                ("data_format".into(), attr(Value::S(b"NHWC".to_vec()))),
                ("dilations".into(), attr(Value::List(ListValue { i: vec![1, 1, 1, 1] }))),
            ],
        );
        let b = self.const_f32(scope, &[c.out_ch as i64], &c.b);
        let name = self.fresh(scope, "BiasAdd");
        let biased = self.node(
            name,
            "BiasAdd",
            vec![conv, b],
            vec![t_float(), ("data_format".into(), attr(Value::S(b"NHWC".to_vec())))],
        );
        self.unary(scope, "Relu", biased)
    }

    /// `x · Wᵀ + b` (PyTorch's `[out, in]` weight transposed to `[in, out]`).
    fn dense(&mut self, scope: &str, x: String, d: &Dense) -> String {
        let mut t = vec![0f32; d.w.len()];
        for o in 0..d.out {
            for i in 0..d.inp {
                t[i * d.out + o] = d.w[o * d.inp + i];
            }
        }
        let w = self.const_f32(scope, &[d.inp as i64, d.out as i64], &t);
        let name = self.fresh(scope, "MatMul");
        let mm = self.node(
            name,
            "MatMul",
            vec![x, w],
            vec![
                t_float(),
                ("transpose_a".into(), attr(Value::B(false))),
                ("transpose_b".into(), attr(Value::B(false))),
            ],
        );
        let b = self.const_f32(scope, &[d.out as i64], &d.b);
        let name = self.fresh(scope, "BiasAdd");
        self.node(name, "BiasAdd", vec![mm, b], vec![t_float()])
    }

    /// Flattens an NHWC map in PyTorch's NCHW order (the projection was trained on it), for
    /// the batch of one the car feeds.
    fn flatten_nchw(&mut self, scope: &str, x: String) -> String {
        let t = self.transpose(scope, x, &[0, 3, 1, 2]);
        self.reshape(scope, t, &[1, -1])
    }

    fn camera(&mut self, c: &Camera) -> String {
        let scope = format!("racer/{}", c.sensor);
        let input = self.placeholder(
            &input_name(&c.sensor),
            &[1, c.height as i64, c.width as i64, c.channels as i64],
        );
        // The car feeds 0–255 pixel values; the network was trained on [0, 1].
        let k = self.const_f32(&scope, &[], &[1.0 / 255.0]);
        let x = self.binary(&scope, "Mul", input, k);
        let maps: Vec<String> = if c.eyes.len() == 2 {
            let axis = self.scalar_i32(&scope, 3);
            let name = self.fresh(&scope, "Split");
            let split = self.node(
                name,
                "Split",
                vec![axis, x],
                vec![t_float(), ("num_split".into(), attr(Value::I(2)))],
            );
            (0..2)
                .map(|e| {
                    let eye = if e == 0 { split.clone() } else { format!("{split}:1") };
                    let h = self.conv_relu(&scope, eye, &c.eyes[e][0], true);
                    self.conv_relu(&scope, h, &c.eyes[e][1], true)
                })
                .collect()
        } else {
            let h = self.conv_relu(&scope, x, &c.eyes[0][0], true);
            vec![self.conv_relu(&scope, h, &c.eyes[0][1], true)]
        };
        let fused_in = if maps.len() == 2 {
            self.concat(&scope, maps, 3)
        } else {
            maps.into_iter().next().expect("one map")
        };
        let fused = self.conv_relu(&scope, fused_in, &c.fuse, true);
        let flat = self.flatten_nchw(&scope, fused);
        let p = self.dense(&scope, flat, &c.proj);
        self.unary(&scope, "Relu", p)
    }

    fn lidar(&mut self, l: &Lidar) -> String {
        let scope = "racer/LIDAR";
        let input = self.placeholder(&input_name(&l.sensor), &[1, l.beams as i64]);
        let x = self.reshape(scope, input, &[-1, 1, l.beams as i32, 1]);
        let h = self.conv_relu(scope, x, &l.conv1, false);
        let h = self.conv_relu(scope, h, &l.conv2, false);
        // [B, 1, L, C] → PyTorch's [B, C, L] order.
        let flat = self.flatten_nchw(scope, h);
        let p = self.dense(scope, flat, &l.proj);
        self.unary(scope, "Relu", p)
    }
}

/// The serialised GraphDef of `net`.
pub fn graph_def(net: &PolicyNet) -> Vec<u8> {
    let mut b = Builder {
        nodes: Vec::new(),
        count: 0,
    };
    let mut feats: Vec<String> = net.cameras.iter().map(|c| b.camera(c)).collect();
    if let Some(l) = &net.lidar {
        feats.push(b.lidar(l));
    }
    let scope = "racer/actor";
    let mut x = if feats.len() == 1 {
        feats.remove(0)
    } else {
        b.concat(scope, feats, 1)
    };
    for d in &net.hidden {
        let h = b.dense(scope, x, d);
        x = b.unary(scope, "Tanh", h);
    }
    let out = b.dense(scope, x, &net.out);
    match net.head {
        Head::Discrete(_) => {
            b.node(OUTPUT_NAME.into(), "Softmax", vec![out], vec![t_float()]);
        }
        Head::Continuous(_) => {
            b.node(OUTPUT_NAME.into(), "Identity", vec![out], vec![t_float()]);
        }
    }
    GraphDef {
        node: b.nodes,
        // TensorFlow 1.15's producer version: what the simapp's TF writes and the car reads.
        versions: Some(VersionDef {
            producer: 134,
            min_consumer: 0,
        }),
    }
    .encode_to_vec()
}
