//! A population's random draws are its members' single-run draws, bit for bit, on both CPU
//! backends: the member streams (`MemberRng`) against the device RNG, the unit's noise
//! (`member_noise`, `member_categorical_noise`) and the channel's flips and replaced symbols
//! (`sample_member_flip_mask`, `route_members`, `route_symbols_members`).
//!
//! Here, not in the unit tests: the CPU backends' device RNG is one per process, and every test
//! in this file holds `rng_lock` while it seeds and draws, so no other test draws in between.

use burn::module::Module;
use burn::nn::LinearConfig;
use burn::nn::gru::GruConfig;
use burn::tensor::{Device, Distribution, Int, Shape, Tensor, TensorData};
use burn_comm::agents::MlpConfig;
use burn_comm::device::{BackendKind, rng_lock};
use burn_comm::population::{MemberRng, member_categorical_noise, member_noise};
use burn_comm::{ANetConfig, BitFlipChannelConfig, Discretizer, DiscretizerConfig, Method, Mode};

fn cpu_devices() -> Vec<Device> {
    [BackendKind::Flex, BackendKind::NdArray]
        .into_iter()
        .filter(|b| b.is_compiled())
        .map(|b| b.device().unwrap().autodiff())
        .collect()
}

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_into_vec_as::<f32>().unwrap()
}

#[test]
fn a_member_stream_replays_the_device_rng_draw_for_draw() {
    let _rng = rng_lock();
    let shapes = [vec![4usize], vec![3, 5], vec![1]];
    for device in cpu_devices() {
        for seed in [0u64, 7, 0xdead_beef] {
            device.seed(seed);
            let on_device: Vec<Vec<f32>> = shapes
                .iter()
                .map(|s| {
                    let n = Shape::from(s.clone()).num_elements();
                    values(Tensor::<2>::random([n, 1], Distribution::Default, &device))
                })
                .collect();
            let mut member = MemberRng::seeded(seed);
            for (s, expected) in shapes.iter().zip(&on_device) {
                let got = member.uniform(Shape::from(s.clone()));
                assert_eq!(
                    &got.try_into_vec::<f32>().unwrap(),
                    expected,
                    "seed {seed}, shape {s:?}, {device:?}"
                );
            }
        }
    }
}

#[test]
fn skipping_a_networks_parameters_leaves_the_stream_where_its_initialization_leaves_the_device() {
    let _rng = rng_lock();
    for device in cpu_devices() {
        device.seed(21);
        // Materializing the parameters draws them (Burn draws them lazily, at first use).
        let mlp = MlpConfig::new(5, vec![16, 8], 3).init(&device).valid();
        let next = values(Tensor::<1>::random([6], Distribution::Default, &device));
        let mut member = MemberRng::seeded(21);
        member.skip(mlp.num_params());
        let got = member.uniform([6]).try_into_vec::<f32>().unwrap();
        assert_eq!(got, next, "{device:?}");
        // Without the skip the stream would be elsewhere: the check can fail.
        let fresh = MemberRng::seeded(21)
            .uniform([6])
            .try_into_vec::<f32>()
            .unwrap();
        assert_ne!(fresh, next);
    }
}

/// A recurrent A-Net: its linear layers draw one word per parameter, its GRU layers (Burn's
/// Xavier-normal) a variable number; `skip` + `skip_normal` in visiting order land where its
/// initialization leaves the device, and `drawn` counts the words, so that replaying that many
/// uniforms from the seed lands there too.
#[test]
fn skipping_a_recurrent_anets_normal_draws_leaves_the_stream_where_its_initialization_leaves_the_device()
 {
    let _rng = rng_lock();
    for device in cpu_devices() {
        device.seed(22);
        let anet = ANetConfig::new(4, 3, 2)
            .with_hidden(vec![16, 16])
            .with_recurrent(true)
            .init(&device)
            .valid();
        let next = values(Tensor::<1>::random([6], Distribution::Default, &device));
        let mut member = MemberRng::seeded(22);
        member.skip(anet.mlp().num_params());
        let gru = anet.gru().expect("recurrent");
        for layer in gru {
            member.skip_normal(layer.num_params());
        }
        let words = member.drawn();
        let got = member.uniform([6]).try_into_vec::<f32>().unwrap();
        assert_eq!(got, next, "{device:?}");
        // Normal draws take more than a word each (two per attempt, some rejected).
        let n_gru: usize = gru.iter().map(|l| l.num_params()).sum();
        assert!(
            words >= anet.mlp().num_params() + 2 * n_gru,
            "{words} words"
        );
        device.seed(22);
        let _ = Tensor::<1>::random([words], Distribution::Default, &device);
        let replayed = values(Tensor::<1>::random([6], Distribution::Default, &device));
        assert_eq!(replayed, next, "{device:?}: {words} words replayed");
        // Skipping the GRU's parameters as uniforms would land elsewhere: the check can fail.
        let mut uniform = MemberRng::seeded(22);
        uniform.skip(anet.num_params());
        assert_ne!(uniform.uniform([6]).try_into_vec::<f32>().unwrap(), next);
    }
}

/// A fresh recurrent A-Net's first forward draws its lazy parameters as the bare layers would
/// (embedding, then Burn's `Gru` in its own order, then the output layer): the FLOP counter
/// reads the GRU's weights only after the step. (Here, holding `rng_lock`: the draws are the
/// point.)
#[test]
fn a_fresh_recurrent_anet_draws_its_parameters_in_the_layers_own_order() {
    let _rng = rng_lock();
    for device in cpu_devices() {
        let config = ANetConfig::new(4, 2, 3)
            .with_hidden(vec![8])
            .with_recurrent(true);
        let x = Tensor::<2>::ones([5, 4], &device);
        let m = Tensor::<2>::ones([5, 2], &device);
        device.seed(31);
        let net = config.init(&device);
        let got = values(net.forward(x.clone(), m.clone()));
        // The same layers built bare (what `ANetConfig::init` builds), drawn at first use.
        device.seed(31);
        let embedding = LinearConfig::new(6, 8).init(&device);
        let gru = GruConfig::new(8, 8, true).init(&device);
        let output = LinearConfig::new(8, 3).init(&device);
        let h: Tensor<2> = embedding.forward(Tensor::cat(vec![x, m], 1));
        let h: Tensor<2> = gru.forward(h.unsqueeze_dim(1), None).squeeze_dim(1);
        assert_eq!(got, values(output.forward(h)), "{device:?}");
    }
}

/// A population's noise draw, and the single run's on one member's slice.
type MemberDraw = fn(&Discretizer, &Tensor<3>, Mode, &mut [MemberRng]) -> Option<Tensor<3>>;
type SingleDraw = fn(&Discretizer, &Tensor<2>, Mode) -> Option<Tensor<2>>;

/// For every method and mode: two draws in a row of `member` on `[P, ..]` zeros give, in member
/// p's slice, what `single` draws from the device RNG seeded with member p's seed (the streams
/// advance as the device RNG does).
fn members_draw_their_single_runs_noise(shape: [usize; 3], member: MemberDraw, single: SingleDraw) {
    let _rng = rng_lock();
    let seeds = [3u64, 11, 12];
    assert_eq!(shape[0], seeds.len());
    for device in cpu_devices() {
        for method in Method::ALL {
            for mode in [Mode::Train, Mode::Eval] {
                // GS / ST-GS keep their noise in evaluation (the default): both modes draw.
                let unit = DiscretizerConfig::new(method).init();
                let x = Tensor::<3>::zeros(shape, &device);
                let mut rngs: Vec<_> = seeds.iter().map(|&s| MemberRng::seeded(s)).collect();
                let draws = [
                    member(&unit, &x, mode, &mut rngs),
                    member(&unit, &x, mode, &mut rngs),
                ];
                for (p, &seed) in seeds.iter().enumerate() {
                    device.seed(seed);
                    let xp = x.clone().slice(p..p + 1).squeeze_dim::<2>(0);
                    for (draw, population) in draws.iter().enumerate() {
                        let want = single(&unit, &xp, mode);
                        let got = population
                            .clone()
                            .map(|t| values(t.slice(p..p + 1).squeeze_dim::<2>(0)));
                        assert_eq!(
                            got,
                            want.map(values),
                            "{method} {mode:?} member {p} draw {draw} on {device:?}"
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn member_noise_is_each_members_single_run_noise_bit_for_bit() {
    members_draw_their_single_runs_noise(
        [3, 32, 2],
        member_noise::<3>,
        Discretizer::sample_noise::<2>,
    );
}

#[test]
fn a_populations_flip_mask_is_each_members_single_run_mask_bit_for_bit() {
    let _rng = rng_lock();
    let seeds = [4u64, 9, 10];
    for device in cpu_devices() {
        for channel in [
            BitFlipChannelConfig::new().with_error_prob(0.5).init(),
            BitFlipChannelConfig::new()
                .with_error_prob(0.3)
                .with_per_bit(true)
                .init(),
        ] {
            let like = Tensor::<3>::zeros([3, 64, 3], &device);
            let mut rngs: Vec<_> = seeds.iter().map(|&s| MemberRng::seeded(s)).collect();
            let population = channel.sample_member_flip_mask(&like, &mut rngs);
            let total: f32 = population.clone().sum().into_scalar();
            assert!(total > 10.0, "some bits flip ({total})");
            for (p, &seed) in seeds.iter().enumerate() {
                device.seed(seed);
                let single = channel.sample_flip_mask(&Tensor::<2>::zeros([64, 3], &device));
                let member = population.clone().slice(p..p + 1).squeeze_dim::<2>(0);
                assert_eq!(
                    values(member),
                    values(single),
                    "member {p}, per bit: {}, {device:?}",
                    channel.per_bit()
                );
            }
        }
    }
}

#[test]
fn a_populations_routed_messages_are_each_members_single_run_messages() {
    let _rng = rng_lock();
    let (seeds, batch) = ([5u64, 6], 16);
    for device in cpu_devices() {
        let senders = Tensor::<1, Int>::from_data(TensorData::new(vec![1i64, 0, 1], [3]), &device);
        device.seed(1);
        let sent = Tensor::<3>::random([2 * batch, 2, 4], Distribution::Default, &device)
            .greater_elem(0.5)
            .float();
        for per_receiver in [true, false] {
            let channel = BitFlipChannelConfig::new()
                .with_error_prob(0.5)
                .with_per_receiver(per_receiver)
                .init();
            let mut rngs: Vec<_> = seeds.iter().map(|&s| MemberRng::seeded(s)).collect();
            let population = channel.route_members(sent.clone(), senders.clone(), &mut rngs);
            for (p, &seed) in seeds.iter().enumerate() {
                device.seed(seed);
                let block = sent.clone().slice(p * batch..(p + 1) * batch);
                let single = channel.route(block, senders.clone());
                let member = population.clone().slice(p * batch..(p + 1) * batch);
                assert_eq!(
                    values(member),
                    values(single),
                    "member {p}, per receiver: {per_receiver}, {device:?}"
                );
            }
        }
    }
}

#[test]
fn member_categorical_noise_is_each_members_single_run_noise_bit_for_bit() {
    members_draw_their_single_runs_noise(
        [3, 16, 5],
        member_categorical_noise::<3>,
        Discretizer::sample_categorical_noise::<2>,
    );
}

#[test]
fn a_populations_routed_symbols_are_each_members_single_run_symbols() {
    let _rng = rng_lock();
    let (seeds, batch, vocab) = ([5u64, 6], 16, 4);
    for device in cpu_devices() {
        let senders = Tensor::<1, Int>::from_data(TensorData::new(vec![1i64, 0, 1], [3]), &device);
        device.seed(1);
        // Two senders, messages of 2 one-hot symbols from K = 4 side by side.
        let symbols = Tensor::<3, Int>::random(
            [2 * batch * 2, 2, 1],
            Distribution::Uniform(0.0, 4.0),
            &device,
        );
        let ones = Tensor::<3>::ones([2 * batch * 2, 2, 1], &device);
        let sent = Tensor::<3>::zeros([2 * batch * 2, 2, vocab], &device)
            .scatter(2, symbols, ones, burn::tensor::IndexingUpdateOp::Assign)
            .reshape([2 * batch, 2, 2 * vocab]);
        for per_receiver in [true, false] {
            let channel = BitFlipChannelConfig::new()
                .with_error_prob(0.5)
                .with_per_receiver(per_receiver)
                .init();
            let mut rngs: Vec<_> = seeds.iter().map(|&s| MemberRng::seeded(s)).collect();
            let population =
                channel.route_symbols_members(sent.clone(), senders.clone(), vocab, &mut rngs);
            let changed: f32 = (population.clone().slice([0..2 * batch, 0..2]) - sent.clone())
                .abs()
                .sum()
                .into_scalar();
            assert!(changed > 4.0, "some symbols are replaced ({changed})");
            for (p, &seed) in seeds.iter().enumerate() {
                device.seed(seed);
                let block = sent.clone().slice(p * batch..(p + 1) * batch);
                let single = channel.route_symbols(block, senders.clone(), vocab);
                let member = population.clone().slice(p * batch..(p + 1) * batch);
                assert_eq!(
                    values(member),
                    values(single),
                    "member {p}, per receiver: {per_receiver}, {device:?}"
                );
            }
        }
    }
}
