//! Prints the learner benchmark (what `racer bench-learn` reports), fp32 and bf16:
//! `cargo run --release -p racer-rl --example bench_learn [H W]`.

use racer_rl::policy::Precision;

fn main() -> Result<(), racer_rl::RlError> {
    let args: Vec<usize> = std::env::args().skip(1).filter_map(|a| a.parse().ok()).collect();
    let h = args.first().copied().unwrap_or(120);
    let w = args.get(1).copied().unwrap_or(160);
    let device = racer_rl::DeviceChoice::Auto.resolve()?;
    for precision in [Precision::Fp32, Precision::Bf16] {
        let b = racer_rl::bench::bench_learner(device, precision, h, w, 16, 256, 5)?;
        let threads = tch::get_num_threads();
        println!("device {device:?}, {precision:?}, stereo {h}×{w} + LiDAR 64, threads {threads}");
        println!("  forward batch 1:   {:8.2} ms", b.forward_batch1_ms);
        println!("  forward batch {}:  {:8.2} ms", b.batch_n, b.forward_batch_n_ms);
        println!("  train step @{}:   {:8.2} ms", b.minibatch, b.train_step_ms);
        println!("  forward FLOP/sample {:.2} M", b.forward_flops_per_sample / 1e6);
        let (got, mm) = (b.train_flops_per_s / 1e9, b.matmul_flops_per_s / 1e9);
        println!("  train achieved {got:.1} GFLOP/s; libtorch fp32 matmul {mm:.1} GFLOP/s");
    }
    Ok(())
}
