//! A daemon's iceoryx2 node, and which daemons of a prefix iceoryx2 sees alive or dead.

use super::config::{IpcError, ipc_config, ipc_err};
use super::roles::Role;
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;

/// One daemon's iceoryx2 node (signals are the daemon's own business).
pub fn node(name: &str, prefix: &str) -> Result<Node<ipc::Service>, IpcError> {
    set_log_level(LogLevel::Error);
    let config = ipc_config(prefix)?;
    NodeBuilder::new()
        .name(&NodeName::new(name).map_err(ipc_err("invalid node name"))?)
        .config(&config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(ipc_err("cannot create the node"))
}

/// Calls `f` with every node of the iceoryx2 prefix `prefix` that iceoryx2 sees dead (its process
/// is gone).
fn for_each_dead_node(
    prefix: &str,
    mut f: impl FnMut(&iceoryx2::node::DeadNodeView<ipc::Service>),
) -> Result<(), IpcError> {
    let config = ipc_config(prefix)?;
    Node::<ipc::Service>::list(&config, |state| {
        if let NodeState::Dead(view) = state {
            f(&view);
        }
        CallbackProgression::Continue
    })
    .map_err(ipc_err("cannot list nodes"))
}

/// Removes what dead nodes of an earlier crashed run left behind; returns how many were cleaned.
pub fn clean_dead_nodes(prefix: &str) -> Result<usize, IpcError> {
    let mut cleaned = 0;
    for_each_dead_node(prefix, |view| {
        if view.clone().try_remove_stale_resources().is_ok() {
            cleaned += 1;
        }
    })?;
    Ok(cleaned)
}

/// The daemons of the iceoryx2 prefix `prefix` whose processes iceoryx2 sees alive.
pub fn alive_daemons(prefix: &str) -> Result<Vec<Role>, IpcError> {
    let config = ipc_config(prefix)?;
    let mut alive = Vec::new();
    Node::<ipc::Service>::list(&config, |state| {
        if let NodeState::Alive(view) = state
            && let Some(details) = view.details()
            && let Ok(role) = details.name().as_str().parse::<Role>()
        {
            alive.push(role);
        }
        CallbackProgression::Continue
    })
    .map_err(ipc_err("cannot list nodes"))?;
    Ok(alive)
}

/// The daemons of the iceoryx2 prefix `prefix` that iceoryx2 sees dead. A directory scan: for when
/// a peer is already late, not for every tick.
pub fn dead_daemons(prefix: &str) -> Result<Vec<Role>, IpcError> {
    let mut dead = Vec::new();
    for_each_dead_node(prefix, |view| {
        if let Some(details) = view.details()
            && let Ok(role) = details.name().as_str().parse::<Role>()
        {
            dead.push(role);
        }
    })?;
    Ok(dead)
}
