// The contact-term registry (core/include/dem/contact/law.hpp) against the three places
// that must agree with it: the spec's Params fields (proto/dem/v1/spec.proto), the jobs'
// defaults and validation (resolve_spec), and docs/physics.md, "Contact terms". A term
// added to the law without its field, its range or its docs section fails here.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "dem/contact/law.hpp"
#include "dem/jobs/params_text.hpp"
#include "dem/jobs/run_job.hpp"
#include "model.hpp"

using namespace dem;
using Kind = contact::TermParameter::Kind;
namespace pb = google::protobuf;

namespace {

// At the forces as given (adhesion_scaling "none"), so that any declared adhesion is one
// the core accepts.
v1::JobSpec repose_spec() {
  v1::JobSpec s;
  s.set_kind(v1::REPOSE);
  s.set_preset("test");
  s.mutable_params()->set_adhesion_scaling("none");
  return s;
}

std::string error_field(const v1::JobSpec& s) {
  auto r = jobs::resolve_spec(s);
  return r.ok() ? std::string("<ok>") : r.error().field;
}

std::vector<const contact::TermParameter*> all_parameters() {
  std::vector<const contact::TermParameter*> out;
  for (const contact::ContactTerm& t : contact::contact_terms())
    for (const contact::TermParameter& tp : t.parameters) out.push_back(&tp);
  return out;
}

// Field numbers 1..19 of Params are the material block: contact terms and the density.
constexpr int kMaterialFieldsEnd = 20;

}  // namespace

TEST(ContactTerms, EveryParameterIsAParamsFieldOfItsKindAndEveryMaterialFieldATermsParameter) {
  std::set<std::string> seen;
  for (const auto* tp : all_parameters()) {
    SCOPED_TRACE(tp->field);
    EXPECT_TRUE(seen.insert(tp->field).second) << "declared twice";
    const pb::FieldDescriptor* f = v1::Params::descriptor()->FindFieldByName(tp->field);
    ASSERT_NE(f, nullptr) << "no such field in dem.v1.Params";
    EXPECT_LT(f->number(), kMaterialFieldsEnd) << "a contact parameter belongs in the material block";
    const auto want = tp->kind == Kind::kNumber   ? pb::FieldDescriptor::CPPTYPE_DOUBLE
                      : tp->kind == Kind::kChoice ? pb::FieldDescriptor::CPPTYPE_STRING
                                                  : pb::FieldDescriptor::CPPTYPE_BOOL;
    EXPECT_EQ(f->cpp_type(), want);
    EXPECT_NE(tp->apply, nullptr);
    EXPECT_TRUE((tp->default_text != nullptr) != (tp->default_from != nullptr)) << "one default, text or field";
    if (tp->kind == Kind::kChoice) {
      EXPECT_FALSE(tp->choices.empty());
    }
    if (tp->kind == Kind::kNumber) {
      EXPECT_LT(tp->lo, tp->hi);
    }
  }
  for (int i = 0; i < v1::Params::descriptor()->field_count(); ++i) {
    const pb::FieldDescriptor* f = v1::Params::descriptor()->field(i);
    if (f->number() >= kMaterialFieldsEnd || f->name() == "density") continue;
    EXPECT_TRUE(seen.count(f->name())) << f->name() << " is in the material block but no contact term declares it";
  }
  for (const contact::ContactTerm& t : contact::contact_terms()) EXPECT_NE(t.check, nullptr) << t.name;
}

// Unset, every parameter takes its declared default, and the spec resolves.
TEST(ContactTerms, UnsetParametersTakeTheirDeclaredDefaults) {
  auto r = jobs::resolve_spec(repose_spec());
  ASSERT_TRUE(r.ok()) << r.error().to_string();
  for (const auto* tp : all_parameters()) {
    SCOPED_TRACE(tp->field);
    const std::string expect = tp->default_from ? jobs::param_text(r->params(), tp->default_from) : tp->default_text;
    v1::Params want;
    ASSERT_TRUE(jobs::set_param(want, tp->field, expect).ok());
    EXPECT_EQ(jobs::param_text(r->params(), tp->field), jobs::param_text(want, tp->field));
  }
  // The one derived default follows its source.
  v1::JobSpec s = repose_spec();
  s.mutable_params()->set_adhesion_force(2e-6);
  auto r2 = jobs::resolve_spec(s);
  ASSERT_TRUE(r2.ok());
  EXPECT_EQ(r2->params().wall_adhesion_force(), 2e-6);
}

// Every declared range and choice is enforced by resolve_spec, naming the field: just
// inside each end is accepted, just outside refused.
TEST(ContactTerms, ResolveSpecEnforcesEveryDeclaredRange) {
  for (const auto* tp : all_parameters()) {
    SCOPED_TRACE(tp->field);
    const std::string field = std::string("params.") + tp->field;
    auto with = [&](const std::string& text) {
      v1::JobSpec s = repose_spec();
      EXPECT_TRUE(jobs::set_param(*s.mutable_params(), tp->field, text).ok()) << text;
      // A rolling model needs a rolling friction for the core to accept it; keep the
      // other terms at values the core takes whatever the one under test.
      if (std::string(tp->field) == "rolling_model") s.mutable_params()->set_rolling_friction(0.1);
      return error_field(s);
    };
    auto text_of = [](double v) {
      std::ostringstream o;
      o.precision(17);
      o << v;
      return o.str();
    };
    if (tp->kind == Kind::kNumber) {
      const double span = tp->hi - tp->lo;
      EXPECT_EQ(with(text_of(tp->hi)), "<ok>");
      EXPECT_EQ(with(text_of(tp->hi + 1e-3 * span)), field);
      EXPECT_EQ(with(text_of(tp->lo + 1e-3 * span)), "<ok>");
      EXPECT_EQ(with(text_of(tp->open_below ? tp->lo : tp->lo - 1e-3 * span)), field);
      v1::JobSpec s = repose_spec();
      s.mutable_params()->GetReflection()->SetDouble(
          s.mutable_params(), v1::Params::descriptor()->FindFieldByName(tp->field), std::nan(""));
      EXPECT_EQ(error_field(s), field);
    } else if (tp->kind == Kind::kChoice) {
      for (const char* c : tp->choices) EXPECT_EQ(with(c), "<ok>") << c;
      EXPECT_EQ(with("no-such-choice"), field);
    }
  }
}

namespace {

// Every value of one class's parameters, for telling which class a spec field reached.
std::vector<double> values_of(const contact::InteractionParams& p) {
  return {p.normal.stiffness,           p.normal.restitution,      double(p.normal.law),
          p.tangential.stiffness_ratio, p.tangential.damping_ratio, p.tangential.friction,
          p.adhesion_force,             double(p.rolling.model),   p.rolling.friction,
          p.rolling.damping_ratio,      p.bridge.volume,           p.bridge.surface_tension,
          p.bridge.contact_angle};
}

}  // namespace

// Each parameter reaches the class (pairs, walls or both) it declares, and only that one.
TEST(ContactTerms, EachParameterFillsTheClassItDeclares) {
  v1::JobSpec base = repose_spec();
  base.mutable_params()->set_rolling_friction(0.05);    // so that the rolling model shows
  auto r0 = jobs::resolve_spec(base);
  ASSERT_TRUE(r0.ok()) << r0.error().to_string();
  auto m0 = jobs::detail::make_model(r0->params());
  ASSERT_TRUE(m0.ok());
  for (const auto* tp : all_parameters()) {
    SCOPED_TRACE(tp->field);
    v1::JobSpec s = base;
    std::string text;
    if (tp->kind == Kind::kNumber) {
      std::ostringstream o;
      o.precision(17);
      o << tp->lo + 0.37 * (tp->hi - tp->lo);
      text = o.str();
    } else if (tp->kind == Kind::kChoice) {
      text = tp->choices.back();
    } else {
      text = jobs::param_text(r0->params(), tp->field) == "true" ? "false" : "true";
    }
    if (std::string(tp->field) == "adhesion_force") s.mutable_params()->set_wall_adhesion_force(0);
    ASSERT_TRUE(jobs::set_param(*s.mutable_params(), tp->field, text).ok());
    auto r = jobs::resolve_spec(s);
    ASSERT_TRUE(r.ok()) << r.error().to_string();
    auto m = jobs::detail::make_model(r->params());
    ASSERT_TRUE(m.ok()) << m.error().to_string();
    EXPECT_EQ(values_of(m->config.pp) != values_of(m0->config.pp), tp->fills != contact::Fills::kWalls);
    EXPECT_EQ(values_of(m->config.pw) != values_of(m0->config.pw), tp->fills != contact::Fills::kPairs);
  }
  // A rolling friction of 0 switches the term off, whatever the model.
  v1::JobSpec off = base;
  off.mutable_params()->set_rolling_friction(0);
  off.mutable_params()->set_rolling_model("cdt");
  auto r = jobs::resolve_spec(off);
  ASSERT_TRUE(r.ok());
  auto m = jobs::detail::make_model(r->params());
  ASSERT_TRUE(m.ok());
  EXPECT_EQ(m->config.pp.rolling.model, contact::RollingModel::kNone);
}

// docs/physics.md has a section for each term under its registry name, and the section
// names each of its parameters.
TEST(ContactTerms, EachTermHasItsDocsSectionNamingItsParameters) {
  std::ifstream in(std::string(DEM_SOURCE_DIR) + "/docs/physics.md");
  ASSERT_TRUE(in) << "docs/physics.md";
  std::stringstream text;
  text << in.rdbuf();
  const std::string doc = text.str();
  for (const contact::ContactTerm& t : contact::contact_terms()) {
    SCOPED_TRACE(t.name);
    const std::string heading = std::string("\n### ") + t.name + "\n";
    const auto at = doc.find(heading);
    ASSERT_NE(at, std::string::npos) << "no section " << heading;
    const auto end = doc.find("\n#", at + heading.size());
    const std::string section = doc.substr(at, end == std::string::npos ? std::string::npos : end - at);
    for (const contact::TermParameter& tp : t.parameters)
      EXPECT_NE(section.find(std::string("`") + tp.field), std::string::npos) << tp.field << " not in its section";
  }
}

// The batched pair kernel computes the seed's terms only: any other active term sends the
// pair law to the scalar kernel, so a term the batch lacks can never be skipped.
TEST(ContactTerms, TheBatchedKernelIsUsedOnlyForTheTermsItComputes) {
  contact::InteractionParams p;
  p.adhesion_force = 1e-4;
  EXPECT_TRUE(contact::batch_law_covers(p));
  contact::InteractionParams bridged = p;
  bridged.bridge.volume = 1e-12;
  EXPECT_FALSE(contact::batch_law_covers(bridged));
  contact::InteractionParams rolling = p;
  rolling.rolling.model = contact::RollingModel::kCdt;
  rolling.rolling.friction = 0.1;
  EXPECT_FALSE(contact::batch_law_covers(rolling));
  for (const contact::ContactTerm& t : contact::contact_terms()) {
    if (!t.in_batch_law) {
      EXPECT_NE(t.active, nullptr) << t.name << ": a term the batch lacks must say when it acts";
    }
  }
}
