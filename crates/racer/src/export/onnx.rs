//! The policy as ONNX (`model.onnx`, opset 13): the same inputs (NHWC images, 0–255) and
//! output name as `model.pb`; inside, images are transposed once to NCHW so the convolution
//! weights keep PyTorch's layout.

use super::net::{Camera, Conv, Dense, Head, Lidar, PolicyNet};
use super::proto::{
    onnx_attr_type, onnx_dtype, onnx_shape, type_proto, AttributeProto, GraphProto, ModelProto, NodeProto, OnnxShape,
    OnnxTensorProto, OperatorSetIdProto, TypeProto, ValueInfoProto,
};
use super::{input_name, OUTPUT_NAME};
use prost::Message;

struct Builder {
    nodes: Vec<NodeProto>,
    init: Vec<OnnxTensorProto>,
    inputs: Vec<ValueInfoProto>,
    count: usize,
}

fn ints(name: &str, v: &[i64]) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        ints: v.to_vec(),
        r#type: onnx_attr_type::INTS,
        ..Default::default()
    }
}

fn int(name: &str, v: i64) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        i: v,
        r#type: onnx_attr_type::INT,
        ..Default::default()
    }
}

fn value_info(name: &str, dims: &[i64]) -> ValueInfoProto {
    ValueInfoProto {
        name: name.into(),
        r#type: Some(TypeProto {
            tensor_type: Some(type_proto::Tensor {
                elem_type: onnx_dtype::FLOAT,
                shape: Some(OnnxShape {
                    dim: dims.iter().map(|&d| onnx_shape::Dimension { dim_value: d }).collect(),
                }),
            }),
        }),
    }
}

impl Builder {
    fn fresh(&mut self, scope: &str, op: &str) -> String {
        self.count += 1;
        format!("{scope}/{op}_{}", self.count)
    }

    fn op(&mut self, scope: &str, op: &str, input: Vec<String>, attribute: Vec<AttributeProto>) -> String {
        let out = self.fresh(scope, op);
        self.op_named(out, op, input, attribute)
    }

    fn op_named(&mut self, out: String, op: &str, input: Vec<String>, attribute: Vec<AttributeProto>) -> String {
        self.nodes.push(NodeProto {
            input,
            output: vec![out.clone()],
            name: out.clone(),
            op_type: op.into(),
            attribute,
        });
        out
    }

    fn f32s(&mut self, scope: &str, dims: &[i64], values: &[f32]) -> String {
        let name = self.fresh(scope, "W");
        self.init.push(OnnxTensorProto {
            dims: dims.to_vec(),
            data_type: onnx_dtype::FLOAT,
            name: name.clone(),
            raw_data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        });
        name
    }

    fn i64s(&mut self, scope: &str, values: &[i64]) -> String {
        let name = self.fresh(scope, "I");
        self.init.push(OnnxTensorProto {
            dims: vec![values.len() as i64],
            data_type: onnx_dtype::INT64,
            name: name.clone(),
            raw_data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        });
        name
    }

    fn input(&mut self, name: &str, dims: &[i64]) -> String {
        self.inputs.push(value_info(name, dims));
        name.into()
    }

    fn conv_relu(&mut self, scope: &str, x: String, c: &Conv, two_d: bool) -> String {
        let k = c.kernel as i64;
        let s = c.stride as i64;
        let (wdims, kernel, strides) = if two_d {
            (vec![c.out_ch as i64, c.in_ch as i64, k, k], vec![k, k], vec![s, s])
        } else {
            (vec![c.out_ch as i64, c.in_ch as i64, k], vec![k], vec![s])
        };
        let w = self.f32s(scope, &wdims, &c.w);
        let b = self.f32s(scope, &[c.out_ch as i64], &c.b);
        let y = self.op(
            scope,
            "Conv",
            vec![x, w, b],
            vec![ints("kernel_shape", &kernel), ints("strides", &strides)],
        );
        self.op(scope, "Relu", vec![y], vec![])
    }

    fn dense(&mut self, scope: &str, x: String, d: &Dense) -> String {
        let w = self.f32s(scope, &[d.out as i64, d.inp as i64], &d.w);
        let b = self.f32s(scope, &[d.out as i64], &d.b);
        self.op(scope, "Gemm", vec![x, w, b], vec![int("transB", 1)])
    }

    fn camera(&mut self, c: &Camera) -> String {
        let scope = format!("racer/{}", c.sensor);
        let input = self.input(
            &input_name(&c.sensor),
            &[1, c.height as i64, c.width as i64, c.channels as i64],
        );
        let nchw = self.op(&scope, "Transpose", vec![input], vec![ints("perm", &[0, 3, 1, 2])]);
        let k = self.f32s(&scope, &[], &[1.0 / 255.0]);
        let x = self.op(&scope, "Mul", vec![nchw, k], vec![]);
        let maps: Vec<String> = if c.eyes.len() == 2 {
            let sizes = self.i64s(&scope, &[1, 1]);
            let (l, r) = (self.fresh(&scope, "left"), self.fresh(&scope, "right"));
            self.nodes.push(NodeProto {
                input: vec![x, sizes],
                output: vec![l.clone(), r.clone()],
                name: format!("{scope}/Split"),
                op_type: "Split".into(),
                attribute: vec![int("axis", 1)],
            });
            [l, r]
                .into_iter()
                .enumerate()
                .map(|(e, eye)| {
                    let h = self.conv_relu(&scope, eye, &c.eyes[e][0], true);
                    self.conv_relu(&scope, h, &c.eyes[e][1], true)
                })
                .collect()
        } else {
            let h = self.conv_relu(&scope, x, &c.eyes[0][0], true);
            vec![self.conv_relu(&scope, h, &c.eyes[0][1], true)]
        };
        let fused_in = if maps.len() == 2 {
            self.op(&scope, "Concat", maps, vec![int("axis", 1)])
        } else {
            maps.into_iter().next().expect("one map")
        };
        let fused = self.conv_relu(&scope, fused_in, &c.fuse, true);
        let flat = self.op(&scope, "Flatten", vec![fused], vec![int("axis", 1)]);
        let p = self.dense(&scope, flat, &c.proj);
        self.op(&scope, "Relu", vec![p], vec![])
    }

    fn lidar(&mut self, l: &Lidar) -> String {
        let scope = "racer/LIDAR";
        let input = self.input(&input_name(&l.sensor), &[1, l.beams as i64]);
        let shape = self.i64s(scope, &[-1, 1, l.beams as i64]);
        let x = self.op(scope, "Reshape", vec![input, shape], vec![]);
        let h = self.conv_relu(scope, x, &l.conv1, false);
        let h = self.conv_relu(scope, h, &l.conv2, false);
        let flat = self.op(scope, "Flatten", vec![h], vec![int("axis", 1)]);
        let p = self.dense(scope, flat, &l.proj);
        self.op(scope, "Relu", vec![p], vec![])
    }
}

/// The serialised ONNX model of `net`.
pub fn model(net: &PolicyNet) -> Vec<u8> {
    let mut b = Builder {
        nodes: Vec::new(),
        init: Vec::new(),
        inputs: Vec::new(),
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
        b.op(scope, "Concat", feats, vec![int("axis", 1)])
    };
    for d in &net.hidden {
        let h = b.dense(scope, x, d);
        x = b.op(scope, "Tanh", vec![h], vec![]);
    }
    let out = b.dense(scope, x, &net.out);
    let out_dim = match net.head {
        Head::Discrete(n) => {
            b.op_named(OUTPUT_NAME.into(), "Softmax", vec![out], vec![int("axis", -1)]);
            n
        }
        Head::Continuous(n) => {
            b.op_named(OUTPUT_NAME.into(), "Identity", vec![out], vec![]);
            n
        }
    };
    ModelProto {
        ir_version: 8,
        producer_name: "racer".into(),
        producer_version: env!("CARGO_PKG_VERSION").into(),
        graph: Some(GraphProto {
            node: b.nodes,
            name: "racer_policy".into(),
            initializer: b.init,
            input: b.inputs,
            output: vec![value_info(OUTPUT_NAME, &[1, out_dim as i64])],
        }),
        opset_import: vec![OperatorSetIdProto {
            domain: String::new(),
            version: 13,
        }],
    }
    .encode_to_vec()
}
