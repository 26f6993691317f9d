//! sherd-segment
