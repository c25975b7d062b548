//! Who the learner trains with: the actors that said hello, their liveliness tokens, and the
//! rules by which an actor joins, restarts, is let go and comes back. The roster decides; the
//! [runner](super::runner) drops what an actor that went had in flight.

use std::collections::{HashMap, HashSet};
use std::time::{Duration, Instant};

use csr_protocol::{Hello, Presence};

use crate::intake::ChunkOrder;

/// How long an actor's liveliness token may be gone before the learner lets the actor go. A
/// router can withdraw and redeclare every token it forwards within milliseconds when another
/// client joins (seen in `tests/compose.rs` through `csr router`: all actors "left" and were
/// "back" 7 ms later, and a chunk in between was refused); a token back within this grace is
/// such a flicker, and nothing of the actor's is dropped. A dead actor is let go this much
/// later than its token goes (zenoh's lease is 10 s), a restarted one says hello at once.
const TOKEN_GRACE: Duration = Duration::from_secs(2);

/// How many let-go actors the learner remembers for their return, and for how long: one that
/// comes back later says hello again as a new instance (actors do after a credit silence), so
/// forgetting it loses nothing but its partial episode.
const DEPARTED_KEPT: usize = 1024;
const DEPARTED_FOR: Duration = Duration::from_secs(3600);

/// An actor instance the learner has heard from.
#[derive(Debug)]
pub struct KnownActor {
    /// Its [`Hello::instance`].
    pub instance: u64,
    /// Env steps taken from it.
    pub received_steps: u64,
    /// The largest credit granted to this instance (`Credit::allowed_env_steps`).
    pub granted_steps: u64,
    /// Chunks refused as beyond its credit; past a margin the actor is let go.
    pub overruns: u32,
    /// The policy version lag of its last chunk.
    pub last_lag: u64,
    /// The last chunk taken from this instance (duplicates and replays are refused).
    pub order: ChunkOrder,
    /// Whether it is asked to evaluate: false once it let an evaluation time out, true again
    /// when any result of its arrives.
    pub evaluates: bool,
}

impl KnownActor {
    fn new(instance: u64) -> Self {
        Self {
            instance,
            received_steps: 0,
            granted_steps: 0,
            overruns: 0,
            last_lag: 0,
            order: ChunkOrder::default(),
            evaluates: true,
        }
    }
}

/// What a hello meant.
#[derive(Debug, PartialEq, Eq)]
pub enum Greeting {
    /// An id the roster did not hold.
    New,
    /// The instance it holds, asking again.
    Again,
    /// A new instance of an id it holds: the old one's partial episode and its place in an
    /// evaluation go.
    Restarted,
}

/// The actors the learner trains with, and those it let go.
#[derive(Debug, Default)]
pub struct Roster {
    actors: HashMap<String, KnownActor>,
    /// The actor ids whose liveliness token is there.
    tokens: HashSet<String>,
    /// Known actors whose liveliness token has gone, since when: let go after [`TOKEN_GRACE`]
    /// unless it comes back.
    leaving: HashMap<String, Instant>,
    /// Actors that said hello while their token was not there, since when: let go after
    /// [`TOKEN_GRACE`] unless it comes (usually it follows the hello within milliseconds).
    awaiting_token: HashMap<String, Instant>,
    /// Actors let go, kept in case the same instance comes back (its token returns after a
    /// pause or a network cut that outlasted zenoh's lease on this side only), since when:
    /// at most [`DEPARTED_KEPT`] of them, for at most [`DEPARTED_FOR`].
    departed: HashMap<String, (KnownActor, Instant)>,
}

impl Roster {
    /// The joined actors.
    pub fn actors(&self) -> &HashMap<String, KnownActor> {
        &self.actors
    }

    /// A joined actor, to count what it sent or was granted.
    pub fn get_mut(&mut self, id: &str) -> Option<&mut KnownActor> {
        self.actors.get_mut(id)
    }

    /// Whether `id` has joined.
    pub fn contains(&self, id: &str) -> bool {
        self.actors.contains_key(id)
    }

    /// The joined actors and what the learner knows of each, for credits.
    pub fn iter_mut(&mut self) -> impl Iterator<Item = (&String, &mut KnownActor)> {
        self.actors.iter_mut()
    }

    /// An actor said hello (a query on its own `hello/<id>` key). A hello is a new start:
    /// whatever a departed instance of this id had is gone. An actor whose liveliness token is
    /// not there is let go after [`TOKEN_GRACE`] unless the token comes.
    pub fn hello(&mut self, hello: &Hello) -> Greeting {
        let id = &hello.actor_id;
        self.departed.remove(id);
        let greeting = match self.actors.get_mut(id) {
            None => {
                self.actors
                    .insert(id.clone(), KnownActor::new(hello.instance));
                Greeting::New
            }
            Some(known) if known.instance == hello.instance => Greeting::Again,
            Some(known) => {
                *known = KnownActor::new(hello.instance);
                Greeting::Restarted
            }
        };
        if !self.tokens.contains(id) && !self.leaving.contains_key(id) {
            self.awaiting_token
                .entry(id.clone())
                .or_insert_with(Instant::now);
        }
        greeting
    }

    /// A liveliness token came or went. Returns whether a let-go actor came back (the same
    /// instance, after a pause longer than zenoh's lease: its credit and chunk order go on
    /// where they were).
    pub fn presence(&mut self, change: Presence) -> bool {
        match change {
            Presence::Joined(id) => {
                self.tokens.insert(id.clone());
                self.awaiting_token.remove(&id);
                if self.leaving.remove(&id).is_some() {
                    tracing::info!(actor = %id, "actor's liveliness token back within the grace");
                } else if let Some((actor, _)) = self.departed.remove(&id) {
                    tracing::info!(actor = %id, "actor back");
                    self.actors.insert(id, actor);
                    return true;
                } else {
                    tracing::info!(actor = %id, "actor alive");
                }
            }
            Presence::Left(id) => {
                self.tokens.remove(&id);
                if self.actors.contains_key(&id) {
                    self.leaving.entry(id).or_insert_with(Instant::now);
                }
            }
        }
        false
    }

    /// The actors whose token has been gone (or never came) for [`TOKEN_GRACE`]: they are
    /// to be let go ([`Roster::let_go`]).
    pub fn past_grace(&mut self) -> Vec<String> {
        let gone: Vec<String> = (self.leaving.iter())
            .chain(&self.awaiting_token)
            .filter(|(_, since)| since.elapsed() >= TOKEN_GRACE)
            .map(|(id, _)| id.clone())
            .collect();
        for id in &gone {
            self.leaving.remove(id);
            self.awaiting_token.remove(id);
        }
        gone
    }

    /// Takes `id` off the roster and keeps it in case the same instance comes back.
    pub fn let_go(&mut self, id: &str) {
        if let Some(actor) = self.actors.remove(id) {
            self.departed.insert(id.to_owned(), (actor, Instant::now()));
            prune_departed(&mut self.departed, Instant::now());
        }
    }

    /// The actors an evaluation asks (and waits for): those that have sent training data (a
    /// hello alone does not make an evaluator) and did not let their last evaluation time
    /// out; all that have sent data when every one of them did.
    pub fn evaluators(&self) -> HashSet<String> {
        evaluators(&self.actors)
    }
}

/// See [`Roster::evaluators`].
fn evaluators(actors: &HashMap<String, KnownActor>) -> HashSet<String> {
    let working = || actors.iter().filter(|(_, a)| a.received_steps > 0);
    let answering: HashSet<String> = working()
        .filter(|(_, a)| a.evaluates)
        .map(|(id, _)| id.clone())
        .collect();
    match answering.is_empty() {
        true => working().map(|(id, _)| id.clone()).collect(),
        false => answering,
    }
}

/// Forgets the let-go actors that left more than [`DEPARTED_FOR`] ago, then the oldest beyond
/// [`DEPARTED_KEPT`].
fn prune_departed<T>(departed: &mut HashMap<String, (T, Instant)>, now: Instant) {
    departed.retain(|_, (_, since)| now.saturating_duration_since(*since) < DEPARTED_FOR);
    while departed.len() > DEPARTED_KEPT {
        let oldest = departed.iter().min_by_key(|(_, (_, since))| *since);
        let Some(id) = oldest.map(|(id, _)| id.clone()) else {
            break;
        };
        departed.remove(&id);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hello(id: &str, instance: u64) -> Hello {
        Hello {
            protocol_version: csr_protocol::PROTOCOL_VERSION,
            actor_id: id.into(),
            instance,
            shapes: csr_protocol::bench::antmaze_shapes(),
            host: "host".into(),
            pid: 1,
        }
    }

    #[test]
    fn a_hello_joins_a_second_instance_restarts_and_a_let_go_actor_comes_back_on_its_token() {
        let mut roster = Roster::default();
        assert_eq!(roster.hello(&hello("a0", 1)), Greeting::New);
        assert_eq!(roster.hello(&hello("a0", 1)), Greeting::Again);
        roster.get_mut("a0").unwrap().received_steps = 500;
        assert_eq!(roster.hello(&hello("a0", 2)), Greeting::Restarted);
        assert_eq!(roster.actors()["a0"].received_steps, 0, "a new instance");
        assert!(!roster.presence(Presence::Joined("a0".into())));
        roster.get_mut("a0").unwrap().received_steps = 700;
        roster.let_go("a0");
        assert!(!roster.contains("a0"));
        assert!(roster.presence(Presence::Joined("a0".into())), "back");
        assert_eq!(roster.actors()["a0"].received_steps, 700, "where it was");
        assert!(roster.past_grace().is_empty(), "its token is there");
    }

    #[test]
    fn departed_actors_are_forgotten_after_an_hour_and_beyond_the_cap_oldest_first() {
        let start = Instant::now();
        let at = |secs| start + Duration::from_secs(secs);
        let mut departed: HashMap<String, ((), Instant)> = (0..DEPARTED_KEPT as u64 + 2)
            .map(|i| (format!("a{i}"), ((), at(2 + i))))
            .collect();
        departed.insert("old".into(), ((), start));
        prune_departed(&mut departed, at(DEPARTED_FOR.as_secs() + 1));
        assert_eq!(departed.len(), DEPARTED_KEPT);
        assert!(!departed.contains_key("old"), "gone for more than an hour");
        assert!(!departed.contains_key("a0"), "the oldest beyond the cap");
        assert!(!departed.contains_key("a1"));
        assert!(departed.contains_key("a2"));
    }

    #[test]
    fn an_actor_that_let_an_evaluation_time_out_is_asked_only_when_no_other_is_left() {
        let actor = |received_steps, evaluates| KnownActor {
            received_steps,
            evaluates,
            ..KnownActor::new(1)
        };
        let ids = |set: HashSet<String>| {
            let mut ids: Vec<String> = set.into_iter().collect();
            ids.sort();
            ids
        };
        let mut actors = HashMap::from([
            ("a0".to_string(), actor(500, true)),
            ("ghost".to_string(), actor(500, false)),
            ("new".to_string(), actor(0, true)),
        ]);
        assert_eq!(
            ids(evaluators(&actors)),
            ["a0"],
            "a hello alone does not evaluate"
        );
        actors.remove("a0");
        assert_eq!(
            ids(evaluators(&actors)),
            ["ghost"],
            "the only one left with data"
        );
        actors.clear();
        assert!(evaluators(&actors).is_empty());
    }
}
