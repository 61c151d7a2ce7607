//! Prints the learner benchmark (what `racer bench-learn` reports):
//! `cargo run --release -p racer-rl --example bench_learn [H W]`.

fn main() -> Result<(), racer_rl::RlError> {
    let args: Vec<usize> = std::env::args().skip(1).filter_map(|a| a.parse().ok()).collect();
    let (h, w) = (
        args.first().copied().unwrap_or(120),
        args.get(1).copied().unwrap_or(160),
    );
    let device = racer_rl::DeviceChoice::Auto.resolve()?;
    let b = racer_rl::bench::bench_learner(device, h, w, 16, 256, 5)?;
    println!(
        "device {device:?}, stereo {h}×{w} + LiDAR 64, threads {}",
        tch::get_num_threads()
    );
    println!("forward batch 1:   {:8.2} ms", b.forward_batch1_ms);
    println!("forward batch {}:  {:8.2} ms", b.batch_n, b.forward_batch_n_ms);
    println!("train step @{}:   {:8.2} ms", b.minibatch, b.train_step_ms);
    println!("forward FLOP/sample {:.2} M", b.forward_flops_per_sample / 1e6);
    println!(
        "train achieved {:.1} GFLOP/s; libtorch matmul {:.1} GFLOP/s",
        b.train_flops_per_s / 1e9,
        b.matmul_flops_per_s / 1e9
    );
    Ok(())
}
