use std::io::Cursor;
use std::time::Instant;
use candle_core::{Device, Tensor};
use candle_core::quantized::{gguf_file, GgmlDType, QTensor};
use candle_transformers::models::quantized_llama::ModelWeights;

fn bench(name: &str, w: &ModelWeights) {
    let toks: Vec<u32> = (100..400).collect();
    for &(start, n) in &[(0usize, 80usize), (0, 80)] {
        let mut m = w.clone();
        let t0 = Instant::now();
        let t = Tensor::new(&toks[start..start + n], &Device::Cpu).unwrap().unsqueeze(0).unwrap();
        m.forward(&t, start).unwrap();
        let pre = t0.elapsed();
        let t1 = Instant::now();
        for k in 0..20 {
            let t = Tensor::new(&[toks[k]], &Device::Cpu).unwrap().unsqueeze(0).unwrap();
            m.forward(&t, start + n + k).unwrap();
        }
        println!("{name}: prefill {:.0} tok/s, decode {:.1} tok/s", n as f64 / pre.as_secs_f64(), 20.0 / t1.elapsed().as_secs_f64());
    }
}

fn main() {
    let path = v2x_llm::embedded::default_model_path();
    let mut f = std::fs::File::open(&path).unwrap();
    let ct = gguf_file::Content::read(&mut f).unwrap();
    let names: Vec<String> = ct.tensor_infos.keys().cloned().collect();
    let mut dts = std::collections::BTreeMap::new();
    for n in &names { *dts.entry(format!("{:?}", ct.tensor_infos[n].ggml_dtype)).or_insert(0) += 1; }
    println!("{dts:?}");
    let t0 = Instant::now();
    let mut tensors = Vec::new();
    for n in &names {
        let q = ct.tensor(&mut f, n, &Device::Cpu).unwrap();
        let q = if q.dtype() == GgmlDType::Q4_1 {
            QTensor::quantize(&q.dequantize(&Device::Cpu).unwrap(), GgmlDType::Q8_0).unwrap()
        } else { q };
        tensors.push((n.clone(), q));
    }
    let md: Vec<(&str, &gguf_file::Value)> = ct.metadata.iter().map(|(k, v)| (k.as_str(), v)).collect();
    let tr: Vec<(&str, &QTensor)> = tensors.iter().map(|(k, v)| (k.as_str(), v)).collect();
    let mut buf = Cursor::new(Vec::new());
    gguf_file::write(&mut buf, &md, &tr).unwrap();
    buf.set_position(0);
    let ct2 = gguf_file::Content::read(&mut buf).unwrap();
    let w8 = ModelWeights::from_gguf(ct2, &mut buf, &Device::Cpu).unwrap();
    println!("requant {:.2}s, {} MB", t0.elapsed().as_secs_f64(), buf.get_ref().len() / 1_000_000);
    drop(buf);
    let mut f = std::fs::File::open(&path).unwrap();
    let ct = gguf_file::Content::read(&mut f).unwrap();
    let w4 = ModelWeights::from_gguf(ct, &mut f, &Device::Cpu).unwrap();
    bench("q8_0", &w8);
    bench("q4_1", &w4);
    bench("q8_0", &w8);
}
