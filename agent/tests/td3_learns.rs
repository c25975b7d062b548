//! TD3 learns a tiny 1-d goal-reaching task (no MuJoCo): position x, goal g, action a in [-1, 1],
//! x' = x + 0.2 a, reward -|x' - g|, 20 steps an episode.

use csr_agent::device::Backend;
use csr_agent::td3::{ActionBounds, Batch, Td3};
use csr_config::Td3Config;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

const STEPS: usize = 20;

fn final_distance(td3: &Td3, rng: &mut StdRng, episodes: usize) -> f32 {
    let mut total = 0.0;
    for _ in 0..episodes {
        let (mut x, g): (f32, f32) = (rng.random_range(-1.0..1.0), rng.random_range(-0.8..0.8));
        for _ in 0..STEPS {
            let a = td3.act(&[x, g]).unwrap()[0];
            x = (x + 0.2 * a).clamp(-1.5, 1.5);
        }
        total += (x - g).abs();
    }
    total / episodes as f32
}

#[test]
fn td3_reaches_the_goal_of_a_1d_toy() {
    let config = Td3Config {
        hidden: 64,
        batch_size: 64,
        discount: 0.9,
        ..Td3Config::default()
    };
    let mut td3 = Td3::new(
        2,
        ActionBounds::symmetric(1, 1.0),
        &config,
        Backend::Flex,
        7,
    );
    let mut rng = StdRng::seed_from_u64(7);
    let before = final_distance(&td3, &mut rng, 20);

    let (mut obs, mut act, mut rew, mut next) = (vec![], vec![], vec![], vec![]);
    let (mut x, mut g) = (0.0f32, 0.0f32);
    let mut b = (vec![], vec![], vec![], vec![]);
    let done = vec![0.0; config.batch_size];
    for step in 0..3000 {
        if step % STEPS == 0 {
            (x, g) = (rng.random_range(-1.0..1.0), rng.random_range(-0.8..0.8));
        }
        let a: f32 = if step < 500 {
            rng.random_range(-1.0..1.0)
        } else {
            (td3.act(&[x, g]).unwrap()[0] + 0.2 * rng.random_range(-1.0f32..1.0)).clamp(-1.0, 1.0)
        };
        let x2 = (x + 0.2 * a).clamp(-1.5, 1.5);
        obs.extend([x, g]);
        act.push(a);
        rew.push(-(x2 - g).abs());
        next.extend([x2, g]);
        x = x2;
        if step >= 200 {
            b.0.clear();
            b.1.clear();
            b.2.clear();
            b.3.clear();
            for _ in 0..config.batch_size {
                let i = rng.random_range(0..rew.len());
                b.0.extend_from_slice(&obs[2 * i..2 * i + 2]);
                b.1.push(act[i]);
                b.2.push(rew[i]);
                b.3.extend_from_slice(&next[2 * i..2 * i + 2]);
            }
            let batch = Batch {
                obs: &b.0,
                action: &b.1,
                reward: &b.2,
                next_obs: &b.3,
                done: &done,
            };
            td3.update(&batch).unwrap();
        }
    }
    let after = final_distance(&td3, &mut rng, 20);
    assert!(
        after < 0.1,
        "mean final distance {after} (before training {before})"
    );
    assert!(
        before > 0.2,
        "the untrained policy already solves it ({before}): test is void"
    );
}
