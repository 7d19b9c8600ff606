// placeholder, replaced below
export function startLive() {}
