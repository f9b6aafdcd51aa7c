//! Inference does not allocate: a counting global allocator around
//! `MlpPolicy::act` and `MlpPolicy::predict` (own test binary, one test).

use space_core::dataset::SourceKind;
use space_core::{Action, Policy};
use space_policy::toy::{reach_episodes, ToyConfig};
use space_policy::{Activation, ModelConfig, Source, TrainConfig, Trainer};
use space_testkit::alloc::{allocations_during, CountingAllocator};

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

#[test]
fn inference_does_not_allocate() {
    let eps = reach_episodes(&ToyConfig {
        episodes: 4,
        steps: 20,
        extra_obs: 22,
        source: SourceKind::Robot,
        ..ToyConfig::default()
    });
    for (act, ln) in [(Activation::Relu, false), (Activation::Gelu, true)] {
        let config = TrainConfig {
            model: ModelConfig {
                hidden: vec![256, 256, 256],
                activation: act,
                layer_norm: ln,
            },
            epochs: 1,
            batch_size: 32,
            ..TrainConfig::default()
        };
        let mut tr = Trainer::new(
            config,
            vec![Source::new("arm", eps.clone()).with_proprio_mask(true)],
        )
        .unwrap();
        tr.train().unwrap();
        let mut policy = tr.policy();
        assert!(policy.meta().mask_proprio);
        let obs = policy.feature_spec().observation(&eps[0].steps[3]).unwrap();
        let mut chunk = vec![Action::default(); policy.horizon()];
        let mut raw = vec![0.0f32; policy.horizon() * 7];
        policy.act(&obs, &mut chunk).unwrap(); // warm-up (CPU feature detection)

        let n = allocations_during(|| {
            for _ in 0..100 {
                policy.act(&obs, &mut chunk).unwrap();
                policy.predict(&obs.features, &mut raw).unwrap();
            }
        });
        assert_eq!(n, 0, "{act:?}: {n} allocations in 200 inference calls");

        // the counter does count
        let n = allocations_during(|| drop(std::hint::black_box(vec![1u8; 10])));
        assert_eq!(n, 1);
    }
}
