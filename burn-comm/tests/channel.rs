//! The bit-flip channel of §Error Correction.

mod common;

use burn::tensor::{Device, Int, Tensor, TensorCreationOptions, TensorData};
use burn_comm::{BitFlipChannelConfig, comm_amplitude};
use common::*;

const MESSAGES: usize = 20_000;

fn random_bits(device: &Device, bits: usize) -> Tensor<2> {
    Tensor::<2>::random(
        [MESSAGES, bits],
        burn::tensor::Distribution::Bernoulli(0.5),
        TensorCreationOptions::new(device.clone()),
    )
}

/// Per message, how many bits differ between `a` and `b`.
fn flips_per_message(a: Tensor<2>, b: Tensor<2>) -> Vec<usize> {
    let bits = a.dims()[1];
    values((a - b).abs())
        .chunks(bits)
        .map(|row| row.iter().filter(|v| **v > 0.5).count())
        .collect()
}

fn corrupts_a_fraction_p_of_messages_with_exactly_k_distinct_flips(device: Device) {
    let _rng = rng_lock();
    device.seed(5);
    for (p, k, bits) in [(0.5, 1, 3), (0.2, 2, 5), (1.0, 3, 3), (0.0, 1, 4)] {
        let channel = BitFlipChannelConfig::new()
            .with_error_prob(p)
            .with_flips(k)
            .init();
        let m = random_bits(&device, bits);
        let flips = flips_per_message(m.clone(), channel.forward(m));
        assert!(
            flips.iter().all(|&f| f == 0 || f == k),
            "p={p} k={k}: a message had another count"
        );
        let frac = flips.iter().filter(|&&f| f == k).count() as f64 / MESSAGES as f64;
        let se = (p * (1.0 - p) / MESSAGES as f64).sqrt();
        assert!(
            (frac - p).abs() <= 4.0 * se + 1e-12,
            "p={p}: corrupted fraction {frac}"
        );
    }
}

fn per_bit_flips_follow_a_binomial_count_per_message(device: Device) {
    let _rng = rng_lock();
    device.seed(7);
    let (p, bits) = (1.0 / 6.0, 3);
    // Per bit, k is not used.
    let channel = BitFlipChannelConfig::new()
        .with_error_prob(p)
        .with_flips(3)
        .with_per_bit(true)
        .init();
    assert!(channel.per_bit());
    let m = random_bits(&device, bits);
    let flips = flips_per_message(m.clone(), channel.forward(m));
    // Binomial(3, p): P(0) = (1 − p)³, P(1) = 3p(1 − p)², P(2) = 3p²(1 − p), P(3) = p³.
    let q = 1.0 - p;
    let expected = [q * q * q, 3.0 * p * q * q, 3.0 * p * p * q, p * p * p];
    for (n, e) in expected.iter().enumerate() {
        let frac = flips.iter().filter(|&&f| f == n).count() as f64 / MESSAGES as f64;
        let se = (e * (1.0 - e) / MESSAGES as f64).sqrt();
        assert!(
            (frac - e).abs() <= 4.0 * se + 1e-12,
            "{n} flips: {frac} vs {e}"
        );
    }
}

fn flip_positions_are_uniform(device: Device) {
    let _rng = rng_lock();
    device.seed(6);
    let bits = 4;
    let channel = BitFlipChannelConfig::new()
        .with_error_prob(1.0)
        .with_flips(1)
        .init();
    let mask = values(channel.sample_flip_mask(&random_bits(&device, bits)));
    for pos in 0..bits {
        let count = mask.chunks(bits).filter(|row| row[pos] == 1.0).count() as f64;
        let p = 1.0 / bits as f64;
        let se = (p * (1.0 - p) / MESSAGES as f64).sqrt();
        assert!(
            (count / MESSAGES as f64 - p).abs() <= 4.0 * se,
            "bit {pos}: {count}"
        );
    }
}

fn gradient_is_negated_on_flipped_bits(device: Device) {
    let device = device.autodiff();
    let channel = BitFlipChannelConfig::new().init();
    let m = Tensor::<2>::from_floats([[1.0, 0.0, 0.3], [0.0, 1.0, 0.8]], &device).require_grad();
    let mask = Tensor::<2>::from_floats([[1.0, 0.0, 1.0], [0.0, 0.0, 0.0]], &device);
    let out = channel.forward_with_mask(m.clone(), mask);
    // m' = m + f(1 − 2m): a flipped bit becomes 1 − m, continuous values included.
    assert_close(&values(out.clone()), &[0.0, 0.0, 0.7, 0.0, 1.0, 0.8], 1e-6);
    let grads = (out * Tensor::<2>::from_floats([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]], &device))
        .sum()
        .backward();
    // ∂m'/∂m = 1 − 2f.
    assert_eq!(
        values(m.grad(&grads).unwrap()),
        [-1.0, 2.0, -3.0, 4.0, 5.0, 6.0]
    );
}

fn receivers_get_independent_or_shared_copies_as_configured(device: Device) {
    let _rng = rng_lock();
    device.seed(8);
    let m = random_bits(&device, 3);
    let independent = BitFlipChannelConfig::new().init().deliver(m.clone(), 2);
    let differing = flips_per_message(independent[0].clone(), independent[1].clone());
    let frac = differing.iter().filter(|&&d| d > 0).count() as f64 / MESSAGES as f64;
    // Two independent copies differ unless neither or both flipped the same bit:
    // P(differ) = 1 − (0.25 + 0.25·1/3) = 2/3.
    let se = (2.0 / 9.0 / MESSAGES as f64).sqrt();
    assert!(
        (frac - 2.0 / 3.0).abs() <= 4.0 * se,
        "independent copies differ in {frac}"
    );
    let shared = BitFlipChannelConfig::new()
        .with_per_receiver(false)
        .init()
        .deliver(m.clone(), 3);
    assert_eq!(values(shared[0].clone()), values(shared[2].clone()));
    assert_ne!(values(shared[0].clone()), values(m));
}

fn routing_reads_each_links_sender_through_the_channel(device: Device) {
    let _rng = rng_lock();
    device.seed(10);
    // Two senders, four links: receivers 0 and 1 read sender 0, receiver 2 reads 1 then 0.
    let sent = Tensor::<3>::random(
        [MESSAGES, 2, 3],
        burn::tensor::Distribution::Bernoulli(0.5),
        TensorCreationOptions::new(device.clone()),
    );
    let senders = Tensor::<1, Int>::from_data(TensorData::new(vec![0i64, 0, 1, 0], [4]), &device);
    let link = |t: &Tensor<3>, l: usize| t.clone().narrow(1, l, 1).reshape([MESSAGES, 3]);
    let clean = BitFlipChannelConfig::new()
        .with_error_prob(0.0)
        .init()
        .route(sent.clone(), senders.clone());
    assert_eq!(clean.dims(), [MESSAGES, 4, 3]);
    for (l, s) in [(0, 0), (1, 0), (2, 1), (3, 0)] {
        assert_eq!(values(link(&clean, l)), values(link(&sent, s)), "link {l}");
    }
    let shared = BitFlipChannelConfig::new()
        .with_per_receiver(false)
        .init()
        .route(sent.clone(), senders.clone());
    assert_eq!(
        values(link(&shared, 0)),
        values(link(&shared, 3)),
        "one copy per sender"
    );
    assert_ne!(
        values(link(&shared, 0)),
        values(link(&sent, 0)),
        "and it is corrupted"
    );
    let own = BitFlipChannelConfig::new().init().route(sent, senders);
    let differing = flips_per_message(link(&own, 0), link(&own, 1));
    let frac = differing.iter().filter(|&&d| d > 0).count() as f64 / MESSAGES as f64;
    // Independent copies of one message differ with probability 2/3 (see above).
    let se = (2.0 / 9.0 / MESSAGES as f64).sqrt();
    assert!(
        (frac - 2.0 / 3.0).abs() <= 4.0 * se,
        "copies differ in {frac}"
    );
}

fn more_flips_than_bits_is_refused(device: Device) {
    let _rng = rng_lock();
    let channel = BitFlipChannelConfig::new().with_flips(4).init();
    channel.forward(random_bits(&device, 3));
}

fn comm_amplitude_is_the_mean_absolute_input(device: Device) {
    let x = Tensor::<2>::from_floats([[-2.0, 1.0], [0.0, 3.0]], &device);
    assert_eq!(values(comm_amplitude(x)), [1.5]);
}

on_each_backend!(
    corrupts_a_fraction_p_of_messages_with_exactly_k_distinct_flips,
    per_bit_flips_follow_a_binomial_count_per_message,
    flip_positions_are_uniform,
    gradient_is_negated_on_flipped_bits,
    receivers_get_independent_or_shared_copies_as_configured,
    routing_reads_each_links_sender_through_the_channel,
    comm_amplitude_is_the_mean_absolute_input,
);

#[test]
#[should_panic = "flips (k) = 4 exceeds the message size of 3 bits"]
fn more_flips_than_bits_is_refused_on_the_default_cpu_device() {
    more_flips_than_bits_is_refused(burn_comm::device::default_cpu_device());
}

fn corrupts_three_dimensional_messages_too(device: Device) {
    let _rng = rng_lock();
    device.seed(9);
    // [episodes, links, bits], as the trainer delivers per-link copies.
    let m = Tensor::<3>::random(
        [2000, 9, 3],
        burn::tensor::Distribution::Bernoulli(0.5),
        TensorCreationOptions::new(device.clone()),
    );
    let channel = BitFlipChannelConfig::new().init();
    let out = channel.forward(m.clone());
    let flips: Vec<usize> = values((m - out).abs().reshape([2000 * 9, 3]))
        .chunks(3)
        .map(|row| row.iter().filter(|v| **v > 0.5).count())
        .collect();
    let frac = flips.iter().filter(|&&f| f == 1).count() as f64 / flips.len() as f64;
    assert!(flips.iter().all(|&f| f <= 1));
    assert!(
        (frac - 0.5).abs() < 4.0 * (0.25 / flips.len() as f64).sqrt(),
        "corrupted fraction {frac}"
    );
}

mod three_d {
    use super::*;
    on_each_backend!(corrupts_three_dimensional_messages_too);
}
